//! The wgpu silhouette counter: a render pass draws each view's triangles into a coverage target
//! (red: any triangle, green: boundary-of-interest triangles), a compute pass compares it with the
//! mask and adds the view's four counts into a small storage buffer, and only those counters come
//! back to the host. All views of one call go into one submission; textures are cached by size and
//! buffers grow as needed, so repeated calls allocate nothing.
//!
//! Adapter choice: [`hardware_adapter_available`] tells whether a non-CPU adapter exists, so a
//! caller can pick this backend only where it pays; [`WgpuRasteriser::new`] takes any adapter
//! (lavapipe and llvmpipe included). `WGPU_BACKEND=vulkan|gl` restricts the backends;
//! `XDG_RUNTIME_DIR=/tmp` silences Mesa's warning on software drivers.
//!
//! Agreement with the coverage rule: vertices are snapped to 1/256 px here, and the vertex
//! shader's transform to clip space rounds by far less than 1/256 px, so a rasteriser with 8
//! sub-pixel bits sees the snapped vertices exactly; ties (pixel centres on an edge) then follow
//! the device's rule, top-left on lavapipe, llvmpipe's GL and desktop GPUs. Measured on lavapipe
//! and llvmpipe (GL): the counts equal a reference per-pixel counter exactly
//! (`tests/gpu.rs`).

use std::collections::HashMap;
use std::sync::{Mutex, mpsc};

use anyhow::{Context, Result, anyhow, bail, ensure};

use crate::{Counts, Rasteriser, View};

/// Sub-pixel precision of the snapped vertices: 8 bits, 1/256 px.
const SUBPIXEL: f32 = 256.0;
/// Pixels per counting invocation along a row (`RUN` in `count.wgsl`).
const RUN: u32 = 16;
/// Workgroup side of the counting pass (`@workgroup_size` in `count.wgsl`).
const GROUP: u32 = 16;
/// Counters per view: mask, uncovered, boi_outside, covered.
const COUNTERS: u64 = 4;
/// Bytes of one view's `ViewParams` uniform (the WGSL struct is 24 bytes).
const PARAMS_BYTES: u64 = 32;
/// Distinct buffer sizes kept in the texture cache before the least recently used is dropped.
const MAX_CACHED_SIZES: usize = 8;

/// The instance every adapter query goes through: backends from `WGPU_BACKEND` (all by default).
fn instance() -> Result<wgpu::Instance> {
    if let Ok(name) = std::env::var("WGPU_BACKEND") {
        ensure!(
            !wgpu::Backends::from_comma_list(&name).is_empty(),
            "WGPU_BACKEND={name:?} names no wgpu backend; use vulkan or gl (or unset it)"
        );
    }
    Ok(wgpu::Instance::new(
        wgpu::InstanceDescriptor::new_without_display_handle_from_env(),
    ))
}

/// The adapters that can run both passes (compute shaders are needed for the counting).
fn usable_adapters(instance: &wgpu::Instance) -> Vec<wgpu::Adapter> {
    pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()))
        .into_iter()
        .filter(|a| {
            a.get_downlevel_capabilities()
                .flags
                .contains(wgpu::DownlevelFlags::COMPUTE_SHADERS)
        })
        .collect()
}

/// Whether a hardware (non-CPU) adapter that can run this backend exists under the current
/// `WGPU_BACKEND`. Software rasterisers (lavapipe, llvmpipe, SwiftShader) report
/// [`wgpu::DeviceType::Cpu`] and do not count.
pub fn hardware_adapter_available() -> bool {
    instance()
        .map(|i| {
            usable_adapters(&i)
                .iter()
                .any(|a| is_hardware(&a.get_info()))
        })
        .unwrap_or(false)
}

fn is_hardware(info: &wgpu::AdapterInfo) -> bool {
    info.device_type != wgpu::DeviceType::Cpu
}

/// Preference rank of an adapter (lower is better): with `prefer_hardware` a discrete GPU first
/// and a CPU adapter last, without it a CPU adapter first; Vulkan before GL at equal kind.
fn rank(info: &wgpu::AdapterInfo, prefer_hardware: bool) -> (u8, u8) {
    use wgpu::DeviceType::*;
    let kind = match info.device_type {
        DiscreteGpu => 0,
        IntegratedGpu => 1,
        VirtualGpu => 2,
        Other => 3,
        Cpu => 4,
    };
    let kind = if prefer_hardware { kind } else { 4 - kind };
    let backend = u8::from(info.backend != wgpu::Backend::Vulkan);
    (kind, backend)
}

/// The device-side pieces that never change: device, queue, layouts and pipelines.
struct Gpu {
    info: wgpu::AdapterInfo,
    device: wgpu::Device,
    queue: wgpu::Queue,
    params_layout: wgpu::BindGroupLayout,
    count_layout: wgpu::BindGroupLayout,
    teeth_pipeline: wgpu::RenderPipeline,
    boi_pipeline: wgpu::RenderPipeline,
    count_pipeline: wgpu::ComputePipeline,
    /// Byte stride of one view's uniform (the device's dynamic offset alignment).
    params_stride: u64,
}

/// The wgpu silhouette counter (see the module documentation).
pub struct WgpuRasteriser {
    gpu: Gpu,
    cache: Mutex<Cache>,
}

impl WgpuRasteriser {
    /// Opens a device on the best usable adapter: with `prefer_hardware` a GPU where one exists
    /// (else a software adapter), without it a software adapter where one exists (reproducible
    /// across machines). Fails, naming what to install, when no adapter exists at all.
    pub fn new(prefer_hardware: bool) -> Result<Self> {
        let instance = instance()?;
        let mut adapters = usable_adapters(&instance);
        adapters.sort_by_key(|a| rank(&a.get_info(), prefer_hardware));
        let adapter = adapters.into_iter().next().ok_or_else(|| {
            anyhow!(
                "no wgpu adapter with compute shaders found (WGPU_BACKEND={:?}); install a \
                 Vulkan driver, e.g. `apt-get install mesa-vulkan-drivers libvulkan1` for \
                 lavapipe, or use the CPU backend",
                std::env::var("WGPU_BACKEND").unwrap_or_default()
            )
        })?;
        let gpu = Gpu::new(&adapter)?;
        Ok(Self {
            gpu,
            cache: Mutex::new(Cache::default()),
        })
    }

    /// Whether the chosen adapter is a hardware one (not a software rasteriser).
    pub fn is_hardware(&self) -> bool {
        is_hardware(&self.gpu.info)
    }
}

impl Rasteriser for WgpuRasteriser {
    fn name(&self) -> String {
        let info = &self.gpu.info;
        format!("wgpu ({}, {:?})", info.name, info.backend)
    }

    fn count(&self, views: &[View<'_>]) -> Result<Vec<Counts>> {
        if views.is_empty() {
            return Ok(Vec::new());
        }
        let limit = self.gpu.device.limits().max_texture_dimension_2d;
        for (i, view) in views.iter().enumerate() {
            validate(view, limit).with_context(|| format!("wgpu rasteriser: view {i}"))?;
        }
        let mut cache = self
            .cache
            .lock()
            .map_err(|_| anyhow!("wgpu rasteriser: a previous call panicked"))?;
        let scope = self
            .gpu
            .device
            .push_error_scope(wgpu::ErrorFilter::Validation);
        let counts = self.gpu.run(&mut cache, views);
        if let Some(error) = pollster::block_on(scope.pop()) {
            bail!("wgpu rasteriser on {}: {error}", self.gpu.info.name);
        }
        counts
    }
}

/// Checks what the device would otherwise reject or read out of bounds.
fn validate(view: &View<'_>, max_side: u32) -> Result<()> {
    let (mesh, mask) = (view.mesh, view.mask);
    ensure!(
        mask.width > 0 && mask.height > 0,
        "mask is {}x{}; it must not be empty",
        mask.width,
        mask.height
    );
    ensure!(
        mask.width <= max_side && mask.height <= max_side,
        "mask is {}x{}, above the device's largest texture side {max_side}",
        mask.width,
        mask.height
    );
    ensure!(
        mask.data.len() as u64 == u64::from(mask.width) * u64::from(mask.height),
        "mask has {} bytes, expected width*height = {}x{}",
        mask.data.len(),
        mask.width,
        mask.height
    );
    ensure!(
        mesh.boi.len() == mesh.triangles.len(),
        "mesh has {} boi flags for {} triangles",
        mesh.boi.len(),
        mesh.triangles.len()
    );
    let n = mesh.vertices.len();
    if let Some(t) = mesh
        .triangles
        .iter()
        .position(|t| t.iter().any(|&v| v as usize >= n))
    {
        bail!(
            "triangle {t} {:?} indexes past the {n} vertices",
            mesh.triangles[t]
        );
    }
    if let Some(v) = mesh
        .vertices
        .iter()
        .position(|p| !p[0].is_finite() || !p[1].is_finite())
    {
        bail!("vertex {v} {:?} is not finite", mesh.vertices[v]);
    }
    Ok(())
}

/// Snaps a pixel coordinate to the 1/256 px grid of the coverage rule.
fn snap(v: f32) -> f32 {
    (v * SUBPIXEL).round() / SUBPIXEL
}

/// One view's place in the call's shared buffers.
struct Draw {
    /// Range of its other triangles' indices in the index buffer (drawn into red).
    teeth: std::ops::Range<u32>,
    /// Range of its boundary-of-interest triangles' indices (drawn into red and green).
    boi: std::ops::Range<u32>,
    width: u32,
    height: u32,
}

/// Everything uploaded for one call: snapped vertices of all views, their indices (offset into
/// the shared vertex buffer; per view the other triangles, then the boi ones, so each triangle
/// is drawn once) and one uniform per view.
struct Upload {
    vertices: Vec<[f32; 2]>,
    indices: Vec<u32>,
    params: Vec<u8>,
    draws: Vec<Draw>,
}

impl Upload {
    fn new(views: &[View<'_>], params_stride: u64) -> Self {
        let mut up = Upload {
            vertices: Vec::new(),
            indices: Vec::new(),
            params: vec![0; views.len() * params_stride as usize],
            draws: Vec::with_capacity(views.len()),
        };
        for (i, view) in views.iter().enumerate() {
            let base = up.vertices.len() as u32;
            let mesh = view.mesh;
            up.vertices
                .extend(mesh.vertices.iter().map(|p| [snap(p[0]), snap(p[1])]));
            let tagged = |want: bool| {
                let tris = mesh.triangles.iter().zip(&mesh.boi);
                tris.filter(move |(_, b)| **b == want)
                    .flat_map(move |(t, _)| t.iter().map(move |&v| v + base))
            };
            let start = up.indices.len() as u32;
            up.indices.extend(tagged(false));
            let mid = up.indices.len() as u32;
            up.indices.extend(tagged(true));
            let (width, height) = (view.mask.width, view.mask.height);
            let at = i * params_stride as usize;
            up.params[at..at + 20].copy_from_slice(&view_params(width, height, i as u32));
            up.draws.push(Draw {
                teeth: start..mid,
                boi: mid..up.indices.len() as u32,
                width,
                height,
            });
        }
        up
    }
}

/// The bytes of `ViewParams` (see the shaders): size as f32, size as u32, first counter.
fn view_params(width: u32, height: u32, view: u32) -> [u8; 20] {
    let words = [
        (width as f32).to_bits(),
        (height as f32).to_bits(),
        width,
        height,
        view * COUNTERS as u32,
    ];
    let mut out = [0u8; 20];
    for (o, w) in out.chunks_exact_mut(4).zip(words) {
        o.copy_from_slice(&w.to_le_bytes());
    }
    out
}

/// The textures of one view slot: its coverage target and its mask.
struct Slot {
    coverage: wgpu::TextureView,
    mask_texture: wgpu::Texture,
    mask: wgpu::TextureView,
}

/// The slots of one buffer size, and when they were last used.
#[derive(Default)]
struct SizeEntry {
    slots: Vec<Slot>,
    last_used: u64,
}

/// A buffer that grows (to the next power of two) and is never shrunk.
struct Growable {
    buffer: wgpu::Buffer,
    usage: wgpu::BufferUsages,
    label: &'static str,
}

impl Growable {
    fn new(device: &wgpu::Device, label: &'static str, usage: wgpu::BufferUsages) -> Self {
        let buffer = make_buffer(device, label, usage, 256);
        Self {
            buffer,
            usage,
            label,
        }
    }

    fn ensure(&mut self, device: &wgpu::Device, bytes: u64) {
        if self.buffer.size() < bytes {
            let size = bytes.next_power_of_two().max(256);
            self.buffer = make_buffer(device, self.label, self.usage, size);
        }
    }
}

fn make_buffer(
    device: &wgpu::Device,
    label: &str,
    usage: wgpu::BufferUsages,
    size: u64,
) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage,
        mapped_at_creation: false,
    })
}

/// What is kept between calls: textures by size and the growable buffers.
#[derive(Default)]
struct Cache {
    sizes: HashMap<(u32, u32), SizeEntry>,
    buffers: Option<Buffers>,
    calls: u64,
}

struct Buffers {
    vertices: Growable,
    indices: Growable,
    params: Growable,
    counters: Growable,
    readback: Growable,
}

impl Buffers {
    fn new(device: &wgpu::Device) -> Self {
        use wgpu::BufferUsages as U;
        Self {
            vertices: Growable::new(device, "jawkit vertices", U::VERTEX | U::COPY_DST),
            indices: Growable::new(device, "jawkit indices", U::INDEX | U::COPY_DST),
            params: Growable::new(device, "jawkit view params", U::UNIFORM | U::COPY_DST),
            counters: Growable::new(
                device,
                "jawkit counters",
                U::STORAGE | U::COPY_SRC | U::COPY_DST,
            ),
            readback: Growable::new(device, "jawkit readback", U::MAP_READ | U::COPY_DST),
        }
    }
}

impl Cache {
    /// The slot of every view: the k-th view of a size in this call gets that size's k-th slot,
    /// created on first use. Sizes beyond [`MAX_CACHED_SIZES`] evict the least recently used.
    fn assign_slots(&mut self, device: &wgpu::Device, draws: &[Draw]) -> Vec<((u32, u32), usize)> {
        self.calls += 1;
        let mut used: HashMap<(u32, u32), usize> = HashMap::new();
        let mut out = Vec::with_capacity(draws.len());
        for d in draws {
            let size = (d.width, d.height);
            let k = used.entry(size).or_insert(0);
            let entry = self.sizes.entry(size).or_default();
            entry.last_used = self.calls;
            while entry.slots.len() <= *k {
                entry.slots.push(make_slot(device, d.width, d.height));
            }
            out.push((size, *k));
            *k += 1;
        }
        while self.sizes.len() > MAX_CACHED_SIZES {
            let oldest = self
                .sizes
                .iter()
                .min_by_key(|(_, e)| e.last_used)
                .map(|(s, _)| *s);
            self.sizes.remove(&oldest.expect("the cache is not empty"));
        }
        out
    }

    fn slot(&self, key: ((u32, u32), usize)) -> &Slot {
        &self.sizes[&key.0].slots[key.1]
    }
}

fn make_slot(device: &wgpu::Device, width: u32, height: u32) -> Slot {
    let texture = |label, format, usage| {
        device.create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage,
            view_formats: &[],
        })
    };
    use wgpu::TextureUsages as U;
    let coverage = texture(
        "jawkit coverage",
        wgpu::TextureFormat::Rg8Unorm,
        U::RENDER_ATTACHMENT | U::TEXTURE_BINDING,
    );
    let mask_texture = texture(
        "jawkit mask",
        wgpu::TextureFormat::R8Uint,
        U::TEXTURE_BINDING | U::COPY_DST,
    );
    Slot {
        coverage: coverage.create_view(&Default::default()),
        mask: mask_texture.create_view(&Default::default()),
        mask_texture,
    }
}

impl Gpu {
    fn new(adapter: &wgpu::Adapter) -> Result<Self> {
        let info = adapter.get_info();
        let limits = wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits());
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("jawkit-render"),
            required_limits: limits,
            ..Default::default()
        }))
        .with_context(|| {
            format!(
                "opening a wgpu device on {} ({:?})",
                info.name, info.backend
            )
        })?;
        let align = u64::from(device.limits().min_uniform_buffer_offset_alignment);
        let params_stride = PARAMS_BYTES.div_ceil(align) * align;
        // A driver that rejects a shader or pipeline is an error here, not a panic later.
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let params_layout = params_layout(&device);
        let count_layout = count_layout(&device);
        let (teeth_pipeline, boi_pipeline) = raster_pipelines(&device, &params_layout);
        let count_pipeline = count_pipeline(&device, &params_layout, &count_layout);
        if let Some(error) = pollster::block_on(scope.pop()) {
            bail!(
                "building the wgpu pipelines on {} ({:?}): {error}",
                info.name,
                info.backend
            );
        }
        Ok(Self {
            info,
            device,
            queue,
            params_layout,
            count_layout,
            teeth_pipeline,
            boi_pipeline,
            count_pipeline,
            params_stride,
        })
    }

    /// Uploads, records both passes of every view, submits once and reads the counters back.
    fn run(&self, cache: &mut Cache, views: &[View<'_>]) -> Result<Vec<Counts>> {
        let up = Upload::new(views, self.params_stride);
        let slots = cache.assign_slots(&self.device, &up.draws);
        let device = &self.device;
        let b = cache.buffers.get_or_insert_with(|| Buffers::new(device));
        let counter_bytes = views.len() as u64 * COUNTERS * 4;
        let vertex_bytes: &[u8] = bytemuck::cast_slice(&up.vertices);
        let index_bytes: &[u8] = bytemuck::cast_slice(&up.indices);
        b.vertices.ensure(device, vertex_bytes.len() as u64);
        b.indices.ensure(device, index_bytes.len() as u64);
        b.params.ensure(device, up.params.len() as u64);
        b.counters.ensure(device, counter_bytes);
        b.readback.ensure(device, counter_bytes);
        self.queue.write_buffer(&b.vertices.buffer, 0, vertex_bytes);
        self.queue.write_buffer(&b.indices.buffer, 0, index_bytes);
        self.queue.write_buffer(&b.params.buffer, 0, &up.params);
        for (view, key) in views.iter().zip(&slots) {
            self.write_mask(cache.slot(*key), view);
        }
        let b = cache.buffers.as_ref().expect("created above");
        let mut encoder = device.create_command_encoder(&Default::default());
        encoder.clear_buffer(&b.counters.buffer, 0, Some(counter_bytes));
        let params = self.params_group(&b.params.buffer);
        for (i, (draw, key)) in up.draws.iter().zip(&slots).enumerate() {
            let offset = self.offset(i);
            self.record_raster(&mut encoder, cache.slot(*key), draw, b, &params, offset);
        }
        self.record_counting(&mut encoder, cache, &slots, &up.draws, &params);
        encoder.copy_buffer_to_buffer(&b.counters.buffer, 0, &b.readback.buffer, 0, counter_bytes);
        self.queue.submit([encoder.finish()]);
        self.read_counters(&b.readback.buffer, views.len())
    }

    fn offset(&self, view: usize) -> u32 {
        (view as u64 * self.params_stride) as u32
    }

    fn write_mask(&self, slot: &Slot, view: &View<'_>) {
        let (width, height) = (view.mask.width, view.mask.height);
        self.queue.write_texture(
            slot.mask_texture.as_image_copy(),
            &view.mask.data,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(width),
                rows_per_image: Some(height),
            },
            wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
        );
    }

    fn params_group(&self, params: &wgpu::Buffer) -> wgpu::BindGroup {
        self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("jawkit view params"),
            layout: &self.params_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: params,
                    offset: 0,
                    size: wgpu::BufferSize::new(PARAMS_BYTES),
                }),
            }],
        })
    }

    /// The coverage pass of one view: every triangle into red, the boi ones also into green.
    fn record_raster(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        slot: &Slot,
        draw: &Draw,
        b: &Buffers,
        params: &wgpu::BindGroup,
        offset: u32,
    ) {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("jawkit coverage"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &slot.coverage,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                    store: wgpu::StoreOp::Store,
                },
            })],
            ..Default::default()
        });
        pass.set_bind_group(0, params, &[offset]);
        pass.set_vertex_buffer(0, b.vertices.buffer.slice(..));
        pass.set_index_buffer(b.indices.buffer.slice(..), wgpu::IndexFormat::Uint32);
        for (pipeline, range) in [
            (&self.teeth_pipeline, &draw.teeth),
            (&self.boi_pipeline, &draw.boi),
        ] {
            if !range.is_empty() {
                pass.set_pipeline(pipeline);
                pass.draw_indexed(range.clone(), 0, 0..1);
            }
        }
    }

    /// One compute pass with a dispatch per view.
    fn record_counting(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        cache: &Cache,
        slots: &[((u32, u32), usize)],
        draws: &[Draw],
        params: &wgpu::BindGroup,
    ) {
        let counters = &cache
            .buffers
            .as_ref()
            .expect("created in run")
            .counters
            .buffer;
        let groups: Vec<wgpu::BindGroup> = slots
            .iter()
            .map(|key| self.count_group(cache.slot(*key), counters))
            .collect();
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("jawkit counting"),
            timestamp_writes: None,
        });
        pass.set_pipeline(&self.count_pipeline);
        for (i, (draw, group)) in draws.iter().zip(&groups).enumerate() {
            pass.set_bind_group(0, params, &[self.offset(i)]);
            pass.set_bind_group(1, group, &[]);
            let x = draw.width.div_ceil(RUN * GROUP);
            pass.dispatch_workgroups(x, draw.height.div_ceil(GROUP), 1);
        }
    }

    fn count_group(&self, slot: &Slot, counters: &wgpu::Buffer) -> wgpu::BindGroup {
        self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("jawkit counting inputs"),
            layout: &self.count_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(&slot.coverage),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&slot.mask),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: counters.as_entire_binding(),
                },
            ],
        })
    }

    /// Maps the readback buffer, waits for the submission, and decodes 4 counters per view.
    fn read_counters(&self, readback: &wgpu::Buffer, views: usize) -> Result<Vec<Counts>> {
        let bytes = views as u64 * COUNTERS * 4;
        let slice = readback.slice(..bytes);
        let (tx, rx) = mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .context("waiting for the wgpu device")?;
        rx.recv()
            .context("the wgpu readback callback never ran")?
            .context("mapping the wgpu counters")?;
        let counts = {
            let data = slice
                .get_mapped_range()
                .context("reading the wgpu counters")?;
            let words: Vec<u64> = data
                .chunks_exact(4)
                .map(|w| u64::from(u32::from_le_bytes([w[0], w[1], w[2], w[3]])))
                .collect();
            words
                .chunks_exact(COUNTERS as usize)
                .map(|c| Counts {
                    mask: c[0],
                    uncovered: c[1],
                    boi_outside: c[2],
                    covered: c[3],
                })
                .collect()
        };
        readback.unmap();
        Ok(counts)
    }
}

fn params_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("jawkit view params"),
        entries: &[wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::VERTEX | wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: true,
                min_binding_size: wgpu::BufferSize::new(PARAMS_BYTES),
            },
            count: None,
        }],
    })
}

fn count_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    let texture = |binding, sample_type| wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Texture {
            sample_type,
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        },
        count: None,
    };
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("jawkit counting inputs"),
        entries: &[
            texture(0, wgpu::TextureSampleType::Float { filterable: false }),
            texture(1, wgpu::TextureSampleType::Uint),
            wgpu::BindGroupLayoutEntry {
                binding: 2,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Storage { read_only: false },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            },
        ],
    })
}

/// The teeth and the boi pipelines: the same shaders, writing red, or red and green.
fn raster_pipelines(
    device: &wgpu::Device,
    params: &wgpu::BindGroupLayout,
) -> (wgpu::RenderPipeline, wgpu::RenderPipeline) {
    let module = device.create_shader_module(wgpu::include_wgsl!("shaders/raster.wgsl"));
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("jawkit coverage"),
        bind_group_layouts: &[Some(params)],
        immediate_size: 0,
    });
    let pipeline = |label, write_mask| {
        device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(label),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[Some(wgpu::VertexBufferLayout {
                    array_stride: 8,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &wgpu::vertex_attr_array![0 => Float32x2],
                })],
            },
            primitive: wgpu::PrimitiveState {
                cull_mode: None,
                ..Default::default()
            },
            depth_stencil: None,
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: wgpu::TextureFormat::Rg8Unorm,
                    blend: None,
                    write_mask,
                })],
            }),
            multiview_mask: None,
            cache: None,
        })
    };
    (
        pipeline("jawkit teeth coverage", wgpu::ColorWrites::RED),
        pipeline(
            "jawkit boi coverage",
            wgpu::ColorWrites::RED | wgpu::ColorWrites::GREEN,
        ),
    )
}

fn count_pipeline(
    device: &wgpu::Device,
    params: &wgpu::BindGroupLayout,
    inputs: &wgpu::BindGroupLayout,
) -> wgpu::ComputePipeline {
    let module = device.create_shader_module(wgpu::include_wgsl!("shaders/count.wgsl"));
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("jawkit counting"),
        bind_group_layouts: &[Some(params), Some(inputs)],
        immediate_size: 0,
    });
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some("jawkit counting"),
        layout: Some(&layout),
        module: &module,
        entry_point: Some("cs_main"),
        compilation_options: Default::default(),
        cache: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn snapping_rounds_to_the_nearest_256th() {
        assert_eq!(snap(1.0 + 0.4 / 256.0), 1.0);
        assert_eq!(snap(1.0 + 0.6 / 256.0), 1.0 + 1.0 / 256.0);
        assert_eq!(snap(-2.5), -2.5);
    }

    #[test]
    fn hardware_ranks_before_software_only_when_preferred() {
        let mut gpu = wgpu::AdapterInfo::new(wgpu::DeviceType::DiscreteGpu, wgpu::Backend::Vulkan);
        let cpu = wgpu::AdapterInfo::new(wgpu::DeviceType::Cpu, wgpu::Backend::Vulkan);
        assert!(rank(&gpu, true) < rank(&cpu, true));
        assert!(rank(&cpu, false) < rank(&gpu, false));
        gpu.backend = wgpu::Backend::Gl;
        let vulkan = wgpu::AdapterInfo {
            backend: wgpu::Backend::Vulkan,
            ..gpu.clone()
        };
        assert!(rank(&vulkan, true) < rank(&gpu, true));
    }

    #[test]
    fn view_params_match_the_wgsl_layout() {
        let p = view_params(940, 480, 2);
        assert_eq!(f32::from_le_bytes(p[0..4].try_into().unwrap()), 940.0);
        assert_eq!(f32::from_le_bytes(p[4..8].try_into().unwrap()), 480.0);
        assert_eq!(u32::from_le_bytes(p[8..12].try_into().unwrap()), 940);
        assert_eq!(u32::from_le_bytes(p[12..16].try_into().unwrap()), 480);
        assert_eq!(u32::from_le_bytes(p[16..20].try_into().unwrap()), 8);
    }
}
