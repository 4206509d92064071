// Prepended to every kernel file by src/backend/gpu/pipelines.rs (and by the naga validation
// test), so each family file can use these helpers.

// Linear invocation index for 1-D work spread over a 2-D grid of workgroups: one grid dimension
// holds at most 65535 workgroups, so large tensors wrap into y.
fn linear_index(wg: vec3<u32>, nwg: vec3<u32>, lid: u32, size: u32) -> u32 {
    return (wg.y * nwg.x + wg.x) * size + lid;
}
