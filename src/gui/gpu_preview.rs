//! The live preview on the GPU (the wgpu renderer's paint callbacks).
//!
//! While the light is dragged, each pane the light changes (composite,
//! shading, Lambertian, shadow, refined) draws the object's region through
//! a fragment shader (`gpu_preview.wgsl`) instead of a CPU-computed overlay:
//! the object's albedo, normals, shading and crop, and the background's
//! display codes, are uploaded once per analysis (or per albedo edit, per
//! refined result); a drag frame only writes each pane's uniforms (and the
//! shadow's grid, a few hundred cells a side, when a shadow is cast). The
//! shader does the CPU preview's maths with its 8-bit sRGB rounding at each
//! step ([`super::render::preview_scaled`]), so both agree within a code
//! value; at rest the display-resolution pass replaces it as before.
//!
//! Under the glow renderer (software OpenGL, `--renderer glow`) or with
//! `--cpu-preview` the CPU path at the panes' scale stays in use.

use std::collections::HashMap;
use std::sync::Arc;

use eframe::egui::{self, ColorImage};
use eframe::egui_wgpu::{self, wgpu};

use crate::buffer::{Plane, Rect};
use crate::pipeline::ObjectAnalysis;
use crate::shadow::ShadowLayer;

use super::edit::LightEdit;

/// The wgpu target the preview's pipeline draws into: the window's
/// surface format, one sample, no depth buffer (eframe's defaults, which
/// `run_native` keeps; a multisampled window would need them here too).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GpuTarget {
    pub format: wgpu::TextureFormat,
}

/// What one frame's panes draw: the object's data (shared, uploaded when
/// they change) and the light. Built by the UI thread per preview update.
pub struct GpuFrame {
    pub analysis: Arc<ObjectAnalysis>,
    /// The harmonized albedo (`None`: the analysis' own albedo).
    pub harmonized: Option<Arc<crate::pipeline::AlbedoResult>>,
    pub refined: Option<Arc<Plane>>,
    pub base_composite: Arc<ColorImage>,
    pub base_shading: Arc<ColorImage>,
    pub shadow: Option<Arc<ShadowLayer>>,
    /// The display region drawn (crop, shadow now and shadow baked in the textures).
    pub region: Rect,
    pub light: LightEdit,
    pub shading_gain: f32,
    pub target: GpuTarget,
}

/// Which of a pane's images the shader writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum GpuLayer {
    Composite = 0,
    Shading = 1,
    Lambertian = 2,
    Shadow = 3,
}

/// One pane's draw: the frame, what to show and where the region lies on
/// screen (points).
struct PaneCallback {
    frame: Arc<GpuFrame>,
    layer: GpuLayer,
    /// Which uniform buffer this pane writes (one per pane drawn this frame).
    slot: usize,
    screen: egui::Rect,
}

/// A paint callback drawing `frame`'s `layer` over `screen` (the region's
/// rect in points, clipped by the painter to its pane). `slot` tells the
/// panes drawn in one frame apart (0, 1, ...).
pub fn pane_shape(
    frame: &Arc<GpuFrame>,
    layer: GpuLayer,
    slot: usize,
    screen: egui::Rect,
) -> egui::Shape {
    egui::Shape::Callback(egui_wgpu::Callback::new_paint_callback(
        screen,
        PaneCallback {
            frame: Arc::clone(frame),
            layer,
            slot,
            screen,
        },
    ))
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Uniforms {
    screen: [f32; 4],
    region: [f32; 4],
    crop: [f32; 4],
    light: [f32; 4],
    direct: [f32; 4],
    ambient: [f32; 4],
    shadow_rect: [f32; 4],
    shadow_extent: [f32; 4],
    flags: [u32; 4],
    misc: [f32; 4],
}

fn rect4(r: Rect) -> [f32; 4] {
    [r.x as f32, r.y as f32, r.width as f32, r.height as f32]
}

impl Uniforms {
    fn new(cb: &PaneCallback, pixels_per_point: f32) -> Self {
        let f = &cb.frame;
        let region = f.region;
        let min = cb.screen.min * pixels_per_point;
        let size = cb.screen.size() * pixels_per_point;
        let per = [
            size.x / region.width.max(1) as f32,
            size.y / region.height.max(1) as f32,
        ];
        let l = f.light.light();
        let colors = f.light.colors();
        let white = f.light.is_white();
        let shadow = f.shadow.as_deref();
        Self {
            screen: [min.x, min.y, per[0].max(1e-6), per[1].max(1e-6)],
            region: rect4(region),
            crop: rect4(f.analysis.rect),
            light: [l.direction.x, l.direction.y, l.direction.z, l.ambient],
            direct: [
                colors.direct[0],
                colors.direct[1],
                colors.direct[2],
                if white { 1.0 } else { 0.0 },
            ],
            ambient: [
                colors.ambient[0],
                colors.ambient[1],
                colors.ambient[2],
                f.shading_gain,
            ],
            shadow_rect: shadow.map_or([0.0; 4], |s| rect4(s.rect)),
            shadow_extent: shadow.map_or([0.0; 4], |s| rect4(s.extent)),
            flags: [
                cb.layer as u32,
                // What `sync` uploads: a refined plane of the crop's size.
                u32::from(f.refined.as_ref().is_some_and(|r| {
                    (r.width, r.height) == (f.analysis.mask.width, f.analysis.mask.height)
                })),
                u32::from(shadow.is_some()),
                u32::from(f.target.format.is_srgb()),
            ],
            misc: [crate::shadow::MATTE_EPS, 0.0, 0.0, 0.0],
        }
    }
}

/// What the textures hold now (pointer identity of the frame's inputs;
/// the resources keep the `Arc`s, so an address is never reused meanwhile).
#[derive(Default)]
struct Uploaded {
    analysis: Option<Arc<ObjectAnalysis>>,
    harmonized: Option<Option<Arc<crate::pipeline::AlbedoResult>>>,
    refined: Option<Option<Arc<Plane>>>,
    base: Option<(Arc<ColorImage>, Arc<ColorImage>)>,
    shadow: Option<Option<Arc<ShadowLayer>>>,
}

fn same<T>(a: Option<&Arc<T>>, b: Option<&Arc<T>>) -> bool {
    match (a, b) {
        (Some(a), Some(b)) => Arc::ptr_eq(a, b),
        (None, None) => true,
        _ => false,
    }
}

/// Whether an optional input was uploaded (the outer `Some`) and is `now`.
fn current<T>(uploaded: &Option<Option<Arc<T>>>, now: Option<&Arc<T>>) -> bool {
    uploaded.as_ref().is_some_and(|u| same(u.as_ref(), now))
}

/// The pipeline, the textures of the current object and one uniform buffer
/// per pane slot, kept in egui_wgpu's callback resources.
struct Resources {
    pipeline: wgpu::RenderPipeline,
    textures_layout: wgpu::BindGroupLayout,
    uniforms_layout: wgpu::BindGroupLayout,
    /// alb, geo, img, tint, refined, base, shadow.
    textures: [Option<wgpu::Texture>; 7],
    bind_group: Option<wgpu::BindGroup>,
    uploaded: Uploaded,
    slots: HashMap<usize, (wgpu::Buffer, wgpu::BindGroup)>,
}

const ALB: usize = 0;
const GEO: usize = 1;
const IMG: usize = 2;
const TINT: usize = 3;
const REF: usize = 4;
const BASE: usize = 5;
const SHADOW: usize = 6;

impl Resources {
    fn new(device: &wgpu::Device, format: wgpu::TextureFormat) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("relight_preview"),
            source: wgpu::ShaderSource::Wgsl(include_str!("gpu_preview.wgsl").into()),
        });
        let entries: Vec<wgpu::BindGroupLayoutEntry> = (0..7)
            .map(|binding| wgpu::BindGroupLayoutEntry {
                binding,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Texture {
                    multisampled: false,
                    sample_type: wgpu::TextureSampleType::Float { filterable: false },
                    view_dimension: wgpu::TextureViewDimension::D2,
                },
                count: None,
            })
            .collect();
        let textures_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("relight_preview_textures"),
            entries: &entries,
        });
        let uniforms_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("relight_preview_uniforms"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: std::num::NonZeroU64::new(
                        std::mem::size_of::<Uniforms>() as u64
                    ),
                },
                count: None,
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("relight_preview"),
            bind_group_layouts: &[Some(&textures_layout), Some(&uniforms_layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("relight_preview"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_main"),
                buffers: &[],
                compilation_options: wgpu::PipelineCompilationOptions::default(),
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_main"),
                targets: &[Some(wgpu::ColorTargetState {
                    format,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
                compilation_options: wgpu::PipelineCompilationOptions::default(),
            }),
            multiview_mask: None,
            cache: None,
        });
        Self {
            pipeline,
            textures_layout,
            uniforms_layout,
            textures: Default::default(),
            bind_group: None,
            uploaded: Uploaded::default(),
            slots: HashMap::new(),
        }
    }

    /// Uploads what changed since the last frame (the first pane's call; the others find all current).
    fn sync(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, f: &GpuFrame) {
        let a = &f.analysis;
        let (w, h) = (a.mask.width, a.mask.height);
        let new_object = !same(self.uploaded.analysis.as_ref(), Some(a));
        if new_object {
            let n = w * h;
            let geo: Vec<[f32; 4]> = (0..n)
                .map(|i| {
                    let v = a.normals.data[i];
                    [v.x, v.y, v.z, a.intrinsic.shading.data[i]]
                })
                .collect();
            let img: Vec<[f32; 4]> = a
                .image
                .data
                .iter()
                .map(|p| [p[0], p[1], p[2], 0.0])
                .collect();
            let tint: Vec<[f32; 4]> = (0..n)
                .map(|i| {
                    let t = a.intrinsic.tint_at(i);
                    [t[0], t[1], t[2], 0.0]
                })
                .collect();
            self.put(device, queue, GEO, (w, h), Texels::Rgba32(&geo));
            self.put(device, queue, IMG, (w, h), Texels::Rgba32(&img));
            self.put(device, queue, TINT, (w, h), Texels::Rgba32(&tint));
            self.uploaded.analysis = Some(Arc::clone(a));
        }
        if new_object || !current(&self.uploaded.harmonized, f.harmonized.as_ref()) {
            let alb = f
                .harmonized
                .as_ref()
                .map_or(&a.intrinsic.albedo, |r| &r.harmonized);
            let texels: Vec<[f32; 4]> = alb
                .data
                .iter()
                .zip(&a.mask.data)
                .map(|(c, m)| [c[0], c[1], c[2], *m])
                .collect();
            self.put(device, queue, ALB, (w, h), Texels::Rgba32(&texels));
            self.uploaded.harmonized = Some(f.harmonized.clone());
        }
        if !current(&self.uploaded.refined, f.refined.as_ref()) {
            match &f.refined {
                Some(r) if r.width == w && r.height == h => {
                    self.put(device, queue, REF, (w, h), Texels::R32(&r.data));
                }
                _ => self.put(device, queue, REF, (1, 1), Texels::R32(&[1.0])),
            }
            self.uploaded.refined = Some(f.refined.clone());
        }
        let base_same = self.uploaded.base.as_ref().is_some_and(|(c, s)| {
            Arc::ptr_eq(c, &f.base_composite) && Arc::ptr_eq(s, &f.base_shading)
        });
        if !base_same {
            let (c, s) = (&f.base_composite, &f.base_shading);
            let texels: Vec<[u8; 4]> = c
                .pixels
                .iter()
                .zip(&s.pixels)
                .map(|(c, s)| [c.r(), c.g(), c.b(), s.r()])
                .collect();
            self.put(
                device,
                queue,
                BASE,
                (c.width(), c.height()),
                Texels::Rgba8(&texels),
            );
            self.uploaded.base = Some((Arc::clone(c), Arc::clone(s)));
        }
        if !current(&self.uploaded.shadow, f.shadow.as_ref()) {
            match &f.shadow {
                Some(s) => {
                    let texels: Vec<[f32; 4]> = s
                        .darkening
                        .data
                        .iter()
                        .zip(&s.matte.data)
                        .map(|(d, m)| [d[0], d[1], d[2], *m])
                        .collect();
                    let size = (s.matte.width, s.matte.height);
                    self.put(device, queue, SHADOW, size, Texels::Rgba32(&texels));
                }
                None => self.put(device, queue, SHADOW, (1, 1), Texels::Rgba32(&[[0.0; 4]])),
            }
            self.uploaded.shadow = Some(f.shadow.clone());
        }
        // Textures written in place keep their bind group; a recreated one drops it.
        if self.bind_group.is_none() {
            self.rebind(device);
        }
    }

    /// Writes `texels` into texture `k`, recreating it when its size or format differs.
    fn put(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        k: usize,
        (w, h): (usize, usize),
        texels: Texels<'_>,
    ) {
        let (w, h) = (w.max(1) as u32, h.max(1) as u32);
        let format = texels.format();
        let fits = self.textures[k]
            .as_ref()
            .is_some_and(|t| t.width() == w && t.height() == h && t.format() == format);
        if !fits {
            self.textures[k] = Some(device.create_texture(&wgpu::TextureDescriptor {
                label: Some("relight_preview_input"),
                size: wgpu::Extent3d {
                    width: w,
                    height: h,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            }));
            // A new texture needs a new bind group.
            self.bind_group = None;
        }
        let Some(texture) = &self.textures[k] else {
            return;
        };
        let bytes = texels.bytes();
        if bytes.len() != (w * h) as usize * format.block_copy_size(None).unwrap_or(4) as usize {
            return;
        }
        queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            bytes,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(w * format.block_copy_size(None).unwrap_or(4)),
                rows_per_image: Some(h),
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
        );
    }

    fn rebind(&mut self, device: &wgpu::Device) {
        let views: Option<Vec<wgpu::TextureView>> = self
            .textures
            .iter()
            .map(|t| t.as_ref().map(|t| t.create_view(&Default::default())))
            .collect();
        let Some(views) = views else {
            self.bind_group = None;
            return;
        };
        let entries: Vec<wgpu::BindGroupEntry<'_>> = views
            .iter()
            .enumerate()
            .map(|(i, v)| wgpu::BindGroupEntry {
                binding: i as u32,
                resource: wgpu::BindingResource::TextureView(v),
            })
            .collect();
        self.bind_group = Some(device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("relight_preview_textures"),
            layout: &self.textures_layout,
            entries: &entries,
        }));
    }

    /// Writes one pane's uniforms (creating its buffer on first use).
    fn write_slot(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        slot: usize,
        u: &Uniforms,
    ) {
        let layout = &self.uniforms_layout;
        let (buffer, _) = self.slots.entry(slot).or_insert_with(|| {
            let buffer = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("relight_preview_uniforms"),
                size: std::mem::size_of::<Uniforms>() as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("relight_preview_uniforms"),
                layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: buffer.as_entire_binding(),
                }],
            });
            (buffer, group)
        });
        queue.write_buffer(buffer, 0, bytemuck::bytes_of(u));
    }
}

/// Texel data for [`Resources::put`].
enum Texels<'a> {
    Rgba32(&'a [[f32; 4]]),
    R32(&'a [f32]),
    Rgba8(&'a [[u8; 4]]),
}

impl Texels<'_> {
    fn format(&self) -> wgpu::TextureFormat {
        match self {
            Texels::Rgba32(_) => wgpu::TextureFormat::Rgba32Float,
            Texels::R32(_) => wgpu::TextureFormat::R32Float,
            Texels::Rgba8(_) => wgpu::TextureFormat::Rgba8Unorm,
        }
    }

    fn bytes(&self) -> &[u8] {
        match self {
            Texels::Rgba32(v) => bytemuck::cast_slice(v),
            Texels::R32(v) => bytemuck::cast_slice(v),
            Texels::Rgba8(v) => bytemuck::cast_slice(v),
        }
    }
}

impl egui_wgpu::CallbackTrait for PaneCallback {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        screen: &egui_wgpu::ScreenDescriptor,
        _encoder: &mut wgpu::CommandEncoder,
        resources: &mut egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        if resources.get::<Resources>().is_none() {
            resources.insert(Resources::new(device, self.frame.target.format));
        }
        if let Some(r) = resources.get_mut::<Resources>() {
            r.sync(device, queue, &self.frame);
            let u = Uniforms::new(self, screen.pixels_per_point);
            r.write_slot(device, queue, self.slot, &u);
        }
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        resources: &egui_wgpu::CallbackResources,
    ) {
        let Some(r) = resources.get::<Resources>() else {
            return;
        };
        let (Some(textures), Some((_, uniforms))) = (&r.bind_group, r.slots.get(&self.slot)) else {
            return;
        };
        pass.set_pipeline(&r.pipeline);
        pass.set_bind_group(0, textures, &[]);
        pass.set_bind_group(1, uniforms, &[]);
        pass.draw(0..3, 0..1);
    }
}
