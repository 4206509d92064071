use anyhow::Result;

pub fn run() -> Result<()> {
    print!("{}", gpu_style::backend::gpu::device::list_report()?);
    Ok(())
}
