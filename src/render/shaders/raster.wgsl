// Coverage pass: every triangle of a view is drawn once into an Rg8Unorm target. The teeth
// pipeline draws the triangles outside the boundary of interest and writes only the red channel,
// the boi pipeline draws the boi ones and writes red and green, so the target holds both
// silhouettes without blending or a depth test.

struct ViewParams {
    // Buffer size in pixels, as floats for the vertex transform.
    size: vec2<f32>,
    // Buffer size in pixels, as integers for the counting pass.
    dims: vec2<u32>,
    // Index of this view's first counter in the counters buffer.
    base: u32,
}

@group(0) @binding(0) var<uniform> view: ViewParams;

// Pixel coordinates (OpenCV: pixel centre (i, j) at (i, j), y down) to clip space. The
// framebuffer's pixel centres are at half-integers, hence the 0.5; both products are exact in f32
// for vertices snapped to 1/256 px, so only the division rounds (by far less than 1/256 px).
@vertex
fn vs_main(@location(0) p: vec2<f32>) -> @builtin(position) vec4<f32> {
    let fb = p + vec2<f32>(0.5, 0.5);
    let ndc = vec2<f32>(fb.x * 2.0 - view.size.x, view.size.y - fb.y * 2.0) / view.size;
    return vec4<f32>(ndc, 0.0, 1.0);
}

@fragment
fn fs_main() -> @location(0) vec4<f32> {
    return vec4<f32>(1.0, 1.0, 1.0, 1.0);
}
