//! The headless wgpu rasterizer.
//!
//! Built once per process ([`GpuRenderer::new`]: instance, adapter, device,
//! pipelines, targets and the padded staging buffer), then one call per frame
//! that writes the uniforms and vertices, draws the target once per sub-sample
//! of the S x S grid (instanced, shifted, blended additively: see
//! `shaders/target.wgsl`) into the camera-sized R8 image, copies it into the
//! staging buffer, maps it, waits, strips the row padding and maps each pixel's
//! sub-sample count to its 8-bit value. No supersampled texture and no
//! resolve pass: on llvmpipe that path was 60 times slower. The sampling model is the CPU twin's (see `cpu.rs`).
//!
//! The adapter is chosen by wgpu's environment conventions (`WGPU_BACKEND`,
//! `WGPU_ADAPTER_NAME`, `WGPU_POWER_PREF`); on a machine without a GPU, Mesa's
//! llvmpipe (GL) or lavapipe (Vulkan) serve.

use super::{RenderError, homography};
use image::GrayImage;
use moment_servo_core::camera::Intrinsics;
use moment_servo_core::target::{MIN_DEPTH_M, Shape, Target, TargetError};
use nalgebra::{Isometry3, Matrix3};
use std::sync::Mutex;

/// Debian packages that give wgpu an adapter on a machine without a GPU.
pub const ADAPTER_PACKAGES: &str = "mesa-vulkan-drivers libvulkan1 (Vulkan, lavapipe) or libegl1 libgl1-mesa-dri (GL, llvmpipe)";

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Uniforms {
    rows: [[f32; 4]; 3],
    mask: [f32; 4],
    /// S, 2/W, -2/H, q.
    samples: [f32; 4],
}

/// Largest supersampling the additive count fits in 8 bits for: q = floor(255/S^2) >= 1.
pub const MAX_GPU_SUPERSAMPLE: u32 = 15;

/// Per-frame resources that change with the target.
struct FrameState {
    vertices: wgpu::Buffer,
    vertex_capacity: u64,
    /// The mask texture's bind group and the identity of the mask it holds.
    mask: Option<(u64, wgpu::BindGroup)>,
}

/// The wgpu renderer. `Sync`: frames from several threads take turns.
pub struct GpuRenderer {
    cam: Intrinsics,
    supersample: u32,
    adapter_info: wgpu::AdapterInfo,
    device: wgpu::Device,
    queue: wgpu::Queue,
    fill_pipeline: wgpu::RenderPipeline,
    mask_pipeline: wgpu::RenderPipeline,
    target_layout: wgpu::BindGroupLayout,
    uniforms: wgpu::Buffer,
    fill_bind: wgpu::BindGroup,
    /// Sub-sample count (times q) -> 8-bit value, indexed by the read-back byte.
    lut: [u8; 256],
    out_texture: wgpu::Texture,
    out_view: wgpu::TextureView,
    staging: wgpu::Buffer,
    padded_row: u32,
    frame: Mutex<FrameState>,
}

impl std::fmt::Debug for GpuRenderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuRenderer")
            .field("adapter", &self.adapter_info.name)
            .field("backend", &self.adapter_info.backend)
            .field("supersample", &self.supersample)
            .finish()
    }
}

fn shader(device: &wgpu::Device, label: &str, source: &str) -> wgpu::ShaderModule {
    device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some(label), source: wgpu::ShaderSource::Wgsl(source.into()) })
}

impl GpuRenderer {
    /// Sets up everything once. Errors: no adapter (naming the packages that
    /// give one), no device, or a camera larger than the adapter allows.
    pub fn new(cam: Intrinsics, supersample: u32) -> Result<Self, RenderError> {
        cam.validate().map_err(RenderError::Camera)?;
        super::check_supersample(supersample)?;
        if supersample > MAX_GPU_SUPERSAMPLE {
            return Err(RenderError::Supersample(supersample));
        }
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pollster::block_on(wgpu::util::initialize_adapter_from_env_or_default(&instance, None))
            .map_err(|e| RenderError::NoAdapter(format!("{e}; install {ADAPTER_PACKAGES}")))?;
        let adapter_info = adapter.get_info();
        let limits = adapter.limits();
        if cam.width > limits.max_texture_dimension_2d || cam.height > limits.max_texture_dimension_2d {
            return Err(RenderError::Gpu(format!(
                "a {} x {} image exceeds the adapter's {} px limit",
                cam.width, cam.height, limits.max_texture_dimension_2d
            )));
        }
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("moment-servo renderer"),
            required_features: wgpu::Features::empty(),
            required_limits: wgpu::Limits::downlevel_webgl2_defaults().using_resolution(limits.clone()),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::MemoryUsage,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| RenderError::Gpu(format!("cannot open the device of adapter {}: {e}", adapter_info.name)))?;

        let target_src = include_str!("../../../../shaders/target.wgsl");
        let target_module = shader(&device, "target.wgsl", target_src);

        let target_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("target bind group layout"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: false },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
            ],
        });
        let target_pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("target pipeline layout"),
            bind_group_layouts: &[Some(&target_layout)],
            immediate_size: 0,
        });
        let vertex_layout = wgpu::VertexBufferLayout {
            array_stride: 8,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &[wgpu::VertexAttribute { format: wgpu::VertexFormat::Float32x2, offset: 0, shader_location: 0 }],
        };
        let add = wgpu::BlendComponent {
            src_factor: wgpu::BlendFactor::One,
            dst_factor: wgpu::BlendFactor::One,
            operation: wgpu::BlendOperation::Add,
        };
        let color = [Some(wgpu::ColorTargetState {
            format: wgpu::TextureFormat::R8Unorm,
            blend: Some(wgpu::BlendState { color: add, alpha: add }),
            write_mask: wgpu::ColorWrites::ALL,
        })];
        let make_target_pipeline = |label: &str, fs: &str| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&target_pl),
                vertex: wgpu::VertexState {
                    module: &target_module,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers: &[Some(vertex_layout.clone())],
                },
                primitive: wgpu::PrimitiveState { cull_mode: None, ..Default::default() },
                depth_stencil: None,
                multisample: wgpu::MultisampleState::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &target_module,
                    entry_point: Some(fs),
                    compilation_options: Default::default(),
                    targets: &color,
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let fill_pipeline = make_target_pipeline("target fill pipeline", "fs_fill");
        let mask_pipeline = make_target_pipeline("target mask pipeline", "fs_mask");
        let uniforms = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("target uniforms"),
            size: std::mem::size_of::<Uniforms>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let texture = |label: &str, w: u32, h: u32, usage: wgpu::TextureUsages| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::R8Unorm,
                usage,
                view_formats: &[],
            })
        };
        let out_texture =
            texture("camera image", cam.width, cam.height, wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC);
        let out_view = out_texture.create_view(&Default::default());
        // A 1x1 placeholder for the mask slot of polygon frames.
        let dummy = texture("no mask", 1, 1, wgpu::TextureUsages::TEXTURE_BINDING);
        let dummy_view = dummy.create_view(&Default::default());
        let fill_bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("target bind group (polygon)"),
            layout: &target_layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: uniforms.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&dummy_view) },
            ],
        });
        let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let padded_row = cam.width.div_ceil(align) * align;
        let image_bytes = padded_row as u64 * cam.height as u64;
        let staging = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback staging"),
            size: image_bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let n = supersample * supersample;
        let q = 255 / n;
        let mut lut = [255u8; 256];
        for (v, out) in lut.iter_mut().enumerate() {
            let count = (v as u32 + q / 2) / q; // the nearest count, saturating at n
            *out = ((count.min(n) * 255 + n / 2) / n) as u8;
        }
        let vertex_capacity = 4096;
        let vertices = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("target vertices"),
            size: vertex_capacity,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Ok(Self {
            cam,
            supersample,
            adapter_info,
            device,
            queue,
            fill_pipeline,
            mask_pipeline,
            target_layout,
            uniforms,
            fill_bind,
            lut,
            out_texture,
            out_view,
            staging,
            padded_row,
            frame: Mutex::new(FrameState { vertices, vertex_capacity, mask: None }),
        })
    }

    /// Whether the adapter is a CPU implementation (llvmpipe, lavapipe, WARP,
    /// SwiftShader): by its device type, or by its name where a backend (GL)
    /// reports a software rasterizer as another type.
    pub fn is_software(&self) -> bool {
        let name = self.adapter_info.name.to_lowercase();
        self.adapter_info.device_type == wgpu::DeviceType::Cpu
            || ["llvmpipe", "lavapipe", "softpipe", "swiftshader", "microsoft basic render"].iter().any(|s| name.contains(s))
    }

    /// The adapter in use, e.g. "llvmpipe (LLVM 15.0.6, 256 bits) (Gl)".
    pub fn adapter_name(&self) -> String {
        format!("{} ({:?})", self.adapter_info.name, self.adapter_info.backend)
    }

    /// Samples per pixel side.
    pub fn supersample(&self) -> u32 {
        self.supersample
    }

    /// The camera the renderer images with.
    pub fn intrinsics(&self) -> &Intrinsics {
        &self.cam
    }

    /// Renders the target at c_T_o.
    pub fn render(&self, target: &Target, c_t_o: &Isometry3<f64>) -> Result<GrayImage, RenderError> {
        for p in target.vertices_in_camera(c_t_o) {
            if !(p.z >= MIN_DEPTH_M) {
                return Err(TargetError::BehindCamera { depth_m: p.z }.into());
            }
        }
        let m = clip_map(&self.cam, c_t_o);
        let (sf, n) = (self.supersample as f32, self.supersample * self.supersample);
        let mut u = Uniforms {
            rows: [[0.0; 4]; 3],
            mask: [1.0; 4],
            samples: [sf, 2.0 / self.cam.width as f32, -2.0 / self.cam.height as f32, (255 / n) as f32 / 255.0],
        };
        for (r, row) in u.rows.iter_mut().enumerate() {
            for c in 0..3 {
                row[c] = m[(r, c)] as f32;
            }
        }
        // A poisoned lock only means another frame panicked mid-way; the state
        // it guards is rewritten below.
        let mut frame = self.frame.lock().unwrap_or_else(|e| e.into_inner());
        let (verts, mask_bind): (Vec<[f32; 2]>, bool) = match &target.shape {
            Shape::Polygon { outline, triangles } => {
                (triangles.iter().flat_map(|t| t.map(|i| [outline[i as usize].x as f32, outline[i as usize].y as f32])).collect(), false)
            }
            Shape::Mask(mk) => {
                let (w, h) = (mk.width_m as f32 / 2.0, mk.height_m as f32 / 2.0);
                u.mask = [mk.width_m as f32, mk.height_m as f32, mk.image.width() as f32, mk.image.height() as f32];
                if frame.mask.as_ref().map(|m| m.0) != Some(mk.id) {
                    let bind = self.upload_mask(&mk.image);
                    frame.mask = Some((mk.id, bind));
                }
                (vec![[-w, -h], [w, -h], [w, h], [-w, -h], [w, h], [-w, h]], true)
            }
        };
        let bytes: &[u8] = bytemuck::cast_slice(&verts);
        if bytes.len() as u64 > frame.vertex_capacity {
            frame.vertex_capacity = (bytes.len() as u64).next_power_of_two();
            frame.vertices = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("target vertices"),
                size: frame.vertex_capacity,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
        }
        self.queue.write_buffer(&frame.vertices, 0, bytes);
        self.queue.write_buffer(&self.uniforms, 0, bytemuck::bytes_of(&u));

        let mut enc = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frame") });
        {
            let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("draw target"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &self.out_view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::BLACK), store: wgpu::StoreOp::Store },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            if mask_bind {
                pass.set_pipeline(&self.mask_pipeline);
                let bind = &frame.mask.as_ref().expect("uploaded above").1;
                pass.set_bind_group(0, bind, &[]);
            } else {
                pass.set_pipeline(&self.fill_pipeline);
                pass.set_bind_group(0, &self.fill_bind, &[]);
            }
            pass.set_vertex_buffer(0, frame.vertices.slice(0..bytes.len() as u64));
            pass.draw(0..verts.len() as u32, 0..n);
        }
        enc.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.out_texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.staging,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_row),
                    rows_per_image: Some(self.cam.height),
                },
            },
            wgpu::Extent3d { width: self.cam.width, height: self.cam.height, depth_or_array_layers: 1 },
        );
        let index = self.queue.submit([enc.finish()]);
        let slice = self.staging.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::Wait { submission_index: Some(index), timeout: None })
            .map_err(|e| RenderError::Gpu(format!("waiting for the frame: {e}")))?;
        rx.recv()
            .map_err(|_| RenderError::Gpu("readback never completed".into()))?
            .map_err(|e| RenderError::Gpu(format!("mapping the readback buffer: {e}")))?;
        let (w, h) = (self.cam.width as usize, self.cam.height as usize);
        let mut pixels = Vec::with_capacity(w * h);
        {
            let view = slice.get_mapped_range().map_err(|e| RenderError::Gpu(format!("reading back: {e}")))?;
            for row in view.chunks(self.padded_row as usize).take(h) {
                pixels.extend(row[..w].iter().map(|&v| self.lut[v as usize]));
            }
        }
        self.staging.unmap();
        drop(frame);
        GrayImage::from_raw(self.cam.width, self.cam.height, pixels).ok_or_else(|| RenderError::Gpu("readback has the wrong size".into()))
    }

    fn upload_mask(&self, img: &GrayImage) -> wgpu::BindGroup {
        let size = wgpu::Extent3d { width: img.width(), height: img.height(), depth_or_array_layers: 1 };
        let tex = self.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("mask"),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::R8Unorm,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        self.queue.write_texture(
            wgpu::TexelCopyTextureInfo { texture: &tex, mip_level: 0, origin: wgpu::Origin3d::ZERO, aspect: wgpu::TextureAspect::All },
            img.as_raw(),
            wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(img.width()), rows_per_image: Some(img.height()) },
            size,
        );
        let view = tex.create_view(&Default::default());
        self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("target bind group (mask)"),
            layout: &self.target_layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: self.uniforms.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&view) },
            ],
        })
    }
}

/// M = N H: object plane -> clip space, with H the framebuffer homography and
/// N = [[2/W, 0, -1], [0, -2/H, 1], [0, 0, 1]] framebuffer -> NDC (y up).
fn clip_map(cam: &Intrinsics, c_t_o: &Isometry3<f64>) -> Matrix3<f64> {
    let (w, h) = (cam.width as f64, cam.height as f64);
    let n = Matrix3::new(2.0 / w, 0.0, -1.0, 0.0, -2.0 / h, 1.0, 0.0, 0.0, 1.0);
    n * homography(cam, c_t_o)
}
