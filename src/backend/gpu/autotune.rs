//! A small autotune: for each shape bucket of an op, the fastest kernel variant measured on this
//! adapter, remembered for the process and persisted as JSON under the user's cache directory
//! (next to the Vulkan pipeline cache), so each bucket is measured once per machine.
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Mutex;

pub struct Autotune {
    picks: Mutex<BTreeMap<String, String>>,
    path: Option<PathBuf>,
}

/// Sizes are bucketed by their next power of two: nearby shapes share a choice.
pub fn bucket(x: usize) -> usize {
    x.max(1).next_power_of_two()
}

impl Autotune {
    pub fn new(info: &wgpu::AdapterInfo, cache_dir: Option<&std::path::Path>) -> Self {
        let key = format!("{}-{}-{}", info.name, info.driver, info.driver_info)
            .chars()
            .map(|c| if c.is_alphanumeric() { c } else { '_' })
            .collect::<String>();
        let path = cache_dir.map(|d| d.join(format!("autotune-{key}.json")));
        let picks = path
            .as_ref()
            .and_then(|p| std::fs::read_to_string(p).ok())
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or_default();
        Autotune { picks: Mutex::new(picks), path }
    }

    pub fn get(&self, key: &str) -> Option<String> {
        self.picks.lock().unwrap().get(key).cloned()
    }

    pub fn put(&self, key: String, variant: &str) {
        let mut picks = self.picks.lock().unwrap();
        picks.insert(key, variant.to_string());
        if let Some(path) = &self.path {
            if let Ok(text) = serde_json::to_string_pretty(&*picks) {
                // a cache of measurements: a failed write only costs a re-measurement
                let _ = crate::fsio::write_atomic(path, text.as_bytes());
            }
        }
    }

    pub fn picks(&self) -> BTreeMap<String, String> {
        self.picks.lock().unwrap().clone()
    }
}
