// Prepended to every kernel file by src/backend/gpu/pipelines.rs (and by the naga validation
// test), so each family file can use these helpers. Index helpers only: nothing here has a
// gradient (no backward).

// Linear invocation index for 1-D work spread over a 2-D grid of workgroups: one grid dimension
// holds at most 65535 workgroups, so large tensors wrap into y.
fn linear_index(wg: vec3<u32>, nwg: vec3<u32>, lid: u32, size: u32) -> u32 {
    return (wg.y * nwg.x + wg.x) * size + lid;
}

// Grid-stride iteration for 1-D kernels: invocation g handles g, g + S, g + 2S, … where S is the
// number of invocations launched. Launchers cap the grid (see gpu::grid_1d): on CPU-type
// adapters each workgroup costs about a microsecond and a half of scheduling, so a few hundred
// workgroups that loop beat tens of thousands that don't.
fn index_stride(nwg: vec3<u32>, size: u32) -> u32 {
    return nwg.x * nwg.y * size;
}

// ⌊n / d⌋ from n and 1/d, and 0 where 1/d is 0, with no division: lavapipe divides lane by lane.
// Exact for n < 2^21 (the launchers' sizes: textures are at most 16,384 texels a side).
fn quotient(n: u32, inv_d: f32) -> u32 {
    return u32((f32(n) + 0.5) * inv_d);
}
