//! The renderer: owns the device, the pipelines, the targets and the cached static layer.

use super::adapter::{self, AdapterSummary, Gpu};
use super::config::RenderConfig;
use super::dirty::{self, DirtyRegion, ReliefModel};
use super::effects;
use super::error::{RenderError, gpu, invalid_view};
use super::geometry::{self, Vertex};
use super::pipelines::{self as pl, Pipelines};
use super::readback::{self, ReadbackBuffer};
use super::splat::{self, GrainLayer, PixelRect, SplatCamera, SplatScratch};
use super::surface;
use crate::camera::Camera;
use crate::view::{SandboxView, SceneView};
use image::{ImageBuffer, Luma, RgbImage};

/// A float image of z-depths along the optical axis, metres (the floor reads the camera
/// height).
pub type DepthImage = ImageBuffer<Luma<f32>, Vec<f32>>;

/// One rendered camera frame.
#[derive(Debug, Clone)]
pub struct Frame {
    /// The colour image, as the RealSense colour stream gives it (8-bit RGB).
    pub rgb: RgbImage,
    /// Z-depth of the surface seen at each pixel, metres.
    pub depth_m: DepthImage,
}

/// What the last [`Renderer::render`] did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RenderStats {
    /// Whether the sand (and box) layer was re-rendered, or reused because it had not changed.
    pub sand_rendered: bool,
    /// Grains splatted after culling the buried ones (of the last re-rendered layer).
    pub grains_drawn: usize,
    /// Grains in the view.
    pub grains_total: usize,
    /// Index of the frame (the camera effects' draw).
    pub frame_index: u64,
    /// CPU time of the grain splat, milliseconds (0 when the layer was reused).
    pub splat_ms: f32,
    /// Pixels of the sand layer re-lit (the whole image for a whole re-render, 0 when the
    /// layer was reused).
    pub sand_pixels: usize,
}

/// How the cached sand layer is brought up to date.
#[derive(Debug, Clone, Copy, PartialEq)]
enum SandUpdate {
    /// It shows the view's sand already.
    Keep,
    /// Only grains the camera does not see changed: remember them, draw nothing.
    KeyOnly,
    /// Re-render everything.
    Whole,
    /// Re-render these rectangles.
    Region(DirtyRegion),
}

/// The uniforms every shader sees (`Globals` in `common.wgsl`; same layout).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Globals {
    view_proj: [[f32; 4]; 4],
    view: [[f32; 4]; 4],
    cam_to_world: [[f32; 4]; 4],
    intrinsics: [f32; 4],
    image: [f32; 4],
    light_dir: [f32; 4],
    light: [f32; 4],
    occlusion: [f32; 4],
    sand_rgb: [f32; 4],
    image_axes: [f32; 4],
    relief: [f32; 4],
    falloff_a: [f32; 4],
    falloff_b: [f32; 4],
}

/// The sand and box last rendered into the static layer, compared bit for bit.
#[derive(Debug, Default)]
struct SandKey {
    centers: Vec<[f32; 3]>,
    albedo: Vec<f32>,
    loose: Vec<bool>,
    radius_bits: u32,
    sandbox: Option<SandboxView>,
}

impl SandKey {
    fn matches(&self, view: &SceneView<'_>) -> bool {
        self.sandbox == Some(view.sandbox)
            && self.radius_bits == view.grains.radius_m.to_bits()
            && bytemuck::cast_slice::<_, u32>(&self.centers)
                == bytemuck::cast_slice::<_, u32>(view.grains.centers_m)
            && bytemuck::cast_slice::<_, u32>(&self.albedo)
                == bytemuck::cast_slice::<_, u32>(view.grains.albedo)
            && self.loose == view.grains.loose
    }

    fn store(&mut self, view: &SceneView<'_>) {
        self.centers.clear();
        self.centers.extend_from_slice(view.grains.centers_m);
        self.albedo.clear();
        self.albedo.extend_from_slice(view.grains.albedo);
        self.loose.clear();
        self.loose.extend_from_slice(view.grains.loose);
        self.radius_bits = view.grains.radius_m.to_bits();
        self.sandbox = Some(view.sandbox);
    }
}

struct Target {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
}

fn target(
    device: &wgpu::Device,
    size: wgpu::Extent3d,
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
    label: &str,
) -> Target {
    let texture = device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size,
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats: &[],
    });
    let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
    Target { texture, view }
}

enum Bound<'a> {
    View(&'a wgpu::TextureView),
    Sampler(&'a wgpu::Sampler),
}

fn bind(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    resources: &[Bound<'_>],
    label: &str,
) -> wgpu::BindGroup {
    let entries: Vec<_> = resources
        .iter()
        .enumerate()
        .map(|(i, b)| wgpu::BindGroupEntry {
            binding: i as u32,
            resource: match b {
                Bound::View(v) => wgpu::BindingResource::TextureView(v),
                Bound::Sampler(s) => wgpu::BindingResource::Sampler(s),
            },
        })
        .collect();
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(label),
        layout,
        entries: &entries,
    })
}

/// Near and far clipping z-depths, metres: the tool may come close to the lens, the table
/// plane lies a little below the floor.
const NEAR_M: f64 = 0.005;
const FAR_EXTRA_M: f64 = 2.0;
/// Vertices in the static mesh's buffer (table, floor slab, 4 walls of 36).
const STATIC_VERTICES: usize = 6 + 6 + 4 * 36;
/// Vertices of one tool box.
const BOX_VERTICES: usize = 36;

/// An off-screen renderer of [`SceneView`]s seen by one camera.
///
/// ```no_run
/// use sandservo_sim::camera::Camera;
/// use sandservo_sim::render::{RenderConfig, Renderer};
/// # fn demo(view: &sandservo_sim::SceneView<'_>) -> Result<(), Box<dyn std::error::Error>> {
/// let camera = Camera::from_spec(&sandservo_scenes::CameraSpec::default())?;
/// let mut renderer = Renderer::new(&camera, RenderConfig::default())?;
/// let frame = renderer.render(view)?;
/// frame.rgb.save("frame.png")?;
/// # Ok(()) }
/// ```
///
/// The sand, box and table are lit once into a cached static layer, re-rendered only when
/// the grains (positions, albedo, radius) or the box change, and then (by default,
/// [`RenderConfig::incremental_sand`]) only in the rectangles the changed grains can alter,
/// with the same pixels as a whole re-render; each frame composites the tool over it and
/// applies the camera effects.
pub struct Renderer {
    gpu: Gpu,
    camera: Camera,
    config: RenderConfig,
    splat_camera: SplatCamera,
    pipelines: Pipelines,
    globals: Globals,
    globals_buffer: wgpu::Buffer,
    globals_group: wgpu::BindGroup,
    /// Z-depth of the surface (nearest of grains and box), uploaded from the CPU.
    surface_depth: Target,
    grain_packed: Target,
    geo_albedo: Target,
    geo_normal: Target,
    geo_depth: Target,
    zbuf: Target,
    relief: Target,
    static_colour: Target,
    out_colour: Target,
    out_depth: Target,
    relief_group: wgpu::BindGroup,
    shade_group: wgpu::BindGroup,
    tool_group: wgpu::BindGroup,
    /// The frame before the camera effects (their blur reads it).
    effects_scratch: Vec<u8>,
    static_vertices: wgpu::Buffer,
    tool_vertices: wgpu::Buffer,
    tool_capacity: usize,
    tool_mesh: Vec<Vertex>,
    colour_readback: ReadbackBuffer,
    depth_readback: ReadbackBuffer,
    layer: GrainLayer,
    scratch: SplatScratch,
    cached: SandKey,
    has_static: bool,
    /// The sandbox whose box and table are in the geometry G-buffer.
    geometry_for: Option<SandboxView>,
    /// The geometry G-buffer's depth on the CPU, merged with the grains by the splat.
    geo_depth_cpu: Vec<f32>,
    /// The relief pass's uniforms, for the CPU bound of its dirty texels.
    relief_model: ReliefModel,
    frame_index: u64,
    stats: RenderStats,
}

impl std::fmt::Debug for Renderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Renderer")
            .field("adapter", &self.gpu.summary)
            .field("camera", &self.camera)
            .field("frame_index", &self.frame_index)
            .finish_non_exhaustive()
    }
}

fn mat(m: nalgebra::Matrix4<f32>) -> [[f32; 4]; 4] {
    // nalgebra is column-major like WGSL's mat4x4: columns go in as they are.
    m.into()
}

impl Renderer {
    /// Opens a device on the configured adapter and builds everything that does not depend on
    /// the scene.
    pub fn new(camera: &Camera, config: RenderConfig) -> Result<Renderer, RenderError> {
        config.validate()?;
        let opened = adapter::open(config.adapter)?;
        // Capture validation errors of the set-up as a typed error instead of wgpu's default
        // handler (which panics).
        let scope = opened
            .device
            .push_error_scope(wgpu::ErrorFilter::Validation);
        let renderer = Self::build(opened, camera, config);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(gpu("creating the renderer", e));
        }
        Ok(renderer)
    }

    fn build(gpu: Gpu, camera: &Camera, config: RenderConfig) -> Renderer {
        let device = &gpu.device;
        let (w, h) = (camera.width_px(), camera.height_px());
        let size = wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        };
        use wgpu::TextureUsages as U;
        let (rt, tb, src, dst) = (
            U::RENDER_ATTACHMENT,
            U::TEXTURE_BINDING,
            U::COPY_SRC,
            U::COPY_DST,
        );
        let surface_depth = target(
            device,
            size,
            pl::DEPTH_M_FORMAT,
            tb | dst | src,
            "surface depth",
        );
        let grain_packed = target(
            device,
            size,
            pl::GRAIN_PACKED_FORMAT,
            tb | dst,
            "grain normal+occlusion+albedo",
        );
        let geo_albedo = target(device, size, pl::GEO_FORMAT, rt | tb, "geometry albedo");
        let geo_normal = target(device, size, pl::GEO_FORMAT, rt | tb, "geometry normal");
        let geo_depth = target(device, size, pl::DEPTH_M_FORMAT, rt | src, "geometry depth");
        let zbuf = target(device, size, pl::ZBUF_FORMAT, rt, "depth buffer");
        let relief_size = wgpu::Extent3d {
            width: w.div_ceil(pl::RELIEF_STEP_PX),
            height: h.div_ceil(pl::RELIEF_STEP_PX),
            depth_or_array_layers: 1,
        };
        let relief = target(device, relief_size, pl::RELIEF_FORMAT, rt | tb, "relief");
        let static_colour = target(device, size, pl::COLOUR_FORMAT, rt | src, "static colour");
        let out_colour = target(
            device,
            size,
            pl::COLOUR_FORMAT,
            rt | tb | src | dst,
            "frame colour",
        );
        let out_depth = target(
            device,
            size,
            pl::DEPTH_M_FORMAT,
            rt | src | dst,
            "frame depth",
        );
        let pipelines = Pipelines::new(device);
        let mut globals = Self::static_globals(camera, &config);
        globals.relief = [
            relief_size.width as f32,
            relief_size.height as f32,
            pl::RELIEF_STEP_PX as f32,
            0.0,
        ];
        let globals_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("globals"),
            size: size_of::<Globals>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let globals_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("globals"),
            layout: &pipelines.globals_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: globals_buffer.as_entire_binding(),
            }],
        });
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("relief"),
            address_mode_u: wgpu::AddressMode::ClampToEdge,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let relief_group = bind(
            device,
            &pipelines.one_texture_layout,
            &[Bound::View(&surface_depth.view)],
            "surface depth (relief)",
        );
        let shade_group = bind(
            device,
            &pipelines.shade_layout,
            &[
                Bound::View(&grain_packed.view),
                Bound::View(&geo_albedo.view),
                Bound::View(&geo_normal.view),
                Bound::View(&relief.view),
                Bound::Sampler(&sampler),
            ],
            "shade inputs",
        );
        let tool_group = bind(
            device,
            &pipelines.one_texture_layout,
            &[Bound::View(&surface_depth.view)],
            "surface depth (tool)",
        );
        let vertex_buffer = |n: usize, label: &str| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: (n * size_of::<Vertex>()) as u64,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let tool_capacity = 4 * BOX_VERTICES;
        let static_vertices = vertex_buffer(STATIC_VERTICES, "sandbox mesh");
        let tool_vertices = vertex_buffer(tool_capacity, "tool mesh");
        let colour_readback = ReadbackBuffer::new(device, w, h, "colour readback");
        let depth_readback = ReadbackBuffer::new(device, w, h, "depth readback");
        let relief_model = ReliefModel {
            cam_to_world: globals.cam_to_world,
            view: globals.view,
            intrinsics: globals.intrinsics,
            light_dir: [
                globals.light_dir[0],
                globals.light_dir[1],
                globals.light_dir[2],
            ],
            camera_height_m: globals.occlusion[3],
            width: w as usize,
            height: h as usize,
            step: pl::RELIEF_STEP_PX as usize,
        };
        Renderer {
            relief_model,
            splat_camera: SplatCamera::new(camera),
            camera: camera.clone(),
            config,
            pipelines,
            globals,
            globals_buffer,
            globals_group,
            surface_depth,
            grain_packed,
            geo_albedo,
            geo_normal,
            geo_depth,
            zbuf,
            relief,
            static_colour,
            out_colour,
            out_depth,
            relief_group,
            shade_group,
            tool_group,
            effects_scratch: Vec::new(),
            static_vertices,
            tool_vertices,
            tool_capacity,
            tool_mesh: Vec::new(),
            colour_readback,
            depth_readback,
            layer: GrainLayer::default(),
            scratch: SplatScratch::default(),
            cached: SandKey::default(),
            has_static: false,
            geometry_for: None,
            geo_depth_cpu: Vec::new(),
            frame_index: 0,
            stats: RenderStats::default(),
            gpu,
        }
    }

    fn static_globals(camera: &Camera, config: &RenderConfig) -> Globals {
        let far_m = camera.height_m() + FAR_EXTRA_M;
        let view = camera.view_matrix();
        let proj = camera.projection_matrix(NEAR_M, far_m);
        let cam_to_world = view
            .try_inverse()
            .unwrap_or_else(nalgebra::Matrix4::identity);
        let [fx, fy] = camera.focal_px().map(|v| v as f32);
        let [cx, cy] = camera.principal_point_px().map(|v| v as f32);
        let l = &config.lighting;
        let (se, ce) = l.key_elevation_rad.sin_cos();
        let (sa, ca) = l.key_azimuth_rad.sin_cos();
        let r = camera.world_to_camera_rotation();
        let s = config.appearance.sand_rgb;
        let f = l.falloff_log;
        // The luminance field is centred on the image, not on the principal point: it was
        // fitted in pixel coordinates of the real images.
        let cx_img = 0.5 * (camera.width_px() as f32 - 1.0);
        let cy_img = 0.5 * (camera.height_px() as f32 - 1.0);
        Globals {
            view_proj: mat(proj * view),
            view: mat(view),
            cam_to_world: mat(cam_to_world),
            intrinsics: [fx, fy, cx, cy],
            image: [
                camera.width_px() as f32,
                camera.height_px() as f32,
                NEAR_M as f32,
                far_m as f32,
            ],
            light_dir: [ce * ca, ce * sa, se, l.ambient_fraction],
            // The key gain makes a flat, unoccluded surface show exactly its colour.
            light: [(1.0 - l.ambient_fraction) / se, l.shadow_strength, 0.0, 0.0],
            occlusion: [
                l.grain_occlusion,
                l.relief_occlusion,
                0.0,
                camera.height_m() as f32,
            ],
            sand_rgb: [s[0], s[1], s[2], config.appearance.albedo_contrast],
            image_axes: [
                r[(0, 0)] as f32,
                r[(0, 1)] as f32,
                r[(1, 0)] as f32,
                r[(1, 1)] as f32,
            ],
            relief: [0.0; 4],
            falloff_a: [f[0], f[1], f[2], f[3]],
            falloff_b: [f[4], cx_img, cy_img, 2.0 / camera.width_px() as f32],
        }
    }

    /// The adapter this renderer runs on.
    pub fn adapter(&self) -> &AdapterSummary {
        &self.gpu.summary
    }

    /// The camera.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The configuration.
    pub fn config(&self) -> &RenderConfig {
        &self.config
    }

    /// What the last render did.
    pub fn last_stats(&self) -> RenderStats {
        self.stats
    }

    /// Sets the index of the next frame (the camera effects of frame `k` are drawn from
    /// `(effects.seed, k)`; the index then increments with every render).
    pub fn set_frame_index(&mut self, frame_index: u64) {
        self.frame_index = frame_index;
    }

    /// Forgets the cached sand layer, so the next render re-renders it (benchmarks).
    pub fn invalidate_sand(&mut self) {
        self.has_static = false;
    }

    /// Renders what the camera sees: colour and z-depth, read back to the CPU.
    pub fn render(&mut self, view: &SceneView<'_>) -> Result<Frame, RenderError> {
        let (rgb, depth) = self.render_checked(view, true)?;
        let (w, h) = (self.camera.width_px(), self.camera.height_px());
        Ok(Frame {
            rgb,
            depth_m: depth.unwrap_or_else(|| DepthImage::new(w, h)),
        })
    }

    /// Renders the colour image only (what the controller's camera gives): the same pixels
    /// as [`Renderer::render`], without reading the depth back.
    pub fn render_colour(&mut self, view: &SceneView<'_>) -> Result<RgbImage, RenderError> {
        Ok(self.render_checked(view, false)?.0)
    }

    fn render_checked(
        &mut self,
        view: &SceneView<'_>,
        want_depth: bool,
    ) -> Result<(RgbImage, Option<DepthImage>), RenderError> {
        validate(view)?;
        let scope = self
            .gpu
            .device
            .push_error_scope(wgpu::ErrorFilter::Validation);
        let result = self.render_inner(view, want_depth);
        let error = pollster::block_on(scope.pop());
        let result = match (result, error) {
            (_, Some(e)) => Err(gpu("rendering", e)),
            (r, None) => r,
        };
        if result.is_err() {
            // Whatever was half-updated is re-rendered next time.
            self.has_static = false;
            self.geometry_for = None;
        }
        result
    }

    /// How grains of physical radius `radius_m` are splatted and surfaced.
    fn splat_params(&self, radius_m: f32) -> splat::SplatParams {
        let a = &self.config.appearance;
        splat::SplatParams {
            cull_depth_radii: self.config.cull_depth_radii,
            radius_scale: a.grain_radius_scale,
            texture_cells_per_radius: a.texture_cells_per_radius,
            crumb_cells_per_radius: a.loose_crumb_cells_per_radius,
            surface: surface::SurfaceParams::new(
                &self.splat_camera,
                self.camera.height_m() as f32,
                radius_m,
                a.grain_radius_scale,
                a.surface_radius_radii,
                a.texture_contrast,
                surface::LooseLook {
                    texture_gain: a.loose_texture_gain,
                    crack_darkening: a.loose_crack_darkening,
                    darkening: a.loose_darkening,
                    open_crack_share: a.loose_open_crack_share,
                },
            ),
        }
    }

    /// Decides how much of the sand layer `view` needs re-rendered.
    fn plan_sand_update(&self, view: &SceneView<'_>, geometry_changed: bool) -> SandUpdate {
        if !self.has_static || geometry_changed {
            return SandUpdate::Whole;
        }
        if self.cached.matches(view) {
            return SandUpdate::Keep;
        }
        let same_frame = self.cached.sandbox == Some(view.sandbox)
            && self.cached.radius_bits == view.grains.radius_m.to_bits();
        if !self.config.incremental_sand || self.config.cull_depth_radii.is_finite() || !same_frame
        {
            return SandUpdate::Whole;
        }
        let r = view.grains.radius_m * self.config.appearance.grain_radius_scale;
        let Some((splat_rect, _min_depth_m)) = dirty::changed_pixels(
            &self.splat_camera,
            &self.cached.centers,
            view.grains.centers_m,
            dirty::GrainLook {
                albedo: &self.cached.albedo,
                loose: &self.cached.loose,
            },
            dirty::GrainLook {
                albedo: view.grains.albedo,
                loose: view.grains.loose,
            },
            r,
        ) else {
            return SandUpdate::Whole;
        };
        if splat_rect.is_empty() {
            return SandUpdate::KeyOnly;
        }
        let (w, h) = (
            self.camera.width_px() as usize,
            self.camera.height_px() as usize,
        );
        let surface = self.splat_params(view.grains.radius_m).surface;
        let merged = splat_rect.grown(surface::surface_reach_px(&surface), w, h);
        // Past half the image a whole re-render costs about the same and needs no bounds.
        if 2 * merged.area() > w * h {
            return SandUpdate::Whole;
        }
        SandUpdate::Region(DirtyRegion {
            splat: splat_rect,
            merged,
            // Filled in once the new surface depth is known.
            relief: PixelRect::full(0, 0),
            shade: merged,
        })
    }

    fn render_inner(
        &mut self,
        view: &SceneView<'_>,
        want_depth: bool,
    ) -> Result<(RgbImage, Option<DepthImage>), RenderError> {
        // The box and table change far more rarely than the sand: their G-buffer is kept.
        let geometry_changed = self.geometry_for != Some(view.sandbox);
        if geometry_changed {
            self.render_geometry(&view.sandbox)?;
        }
        let mut update = self.plan_sand_update(view, geometry_changed);
        let (w, h) = (self.camera.width_px(), self.camera.height_px());
        let mut splat_ms = 0.0;
        let params = self.splat_params(view.grains.radius_m);
        let t = std::time::Instant::now();
        if matches!(update, SandUpdate::Whole | SandUpdate::Region(_)) {
            let region = match update {
                SandUpdate::Region(r) => Some(splat::SplatRegion {
                    grains: r.splat,
                    merged: r.merged,
                }),
                _ => None,
            };
            splat::splat(
                &self.splat_camera,
                &view.grains,
                params,
                &self.geo_depth_cpu,
                &mut self.layer,
                &mut self.scratch,
                region,
            );
        }
        if let SandUpdate::Region(region) = &mut update {
            region.relief = self.relief_model.dirty_texels(
                &self.layer.depth_m,
                region.merged,
                view.grains.radius_m.max(1e-4),
            );
            region.shade = region
                .merged
                .union(&self.relief_model.pixels_reading(region.relief));
        }
        let sand_pixels = match update {
            SandUpdate::Keep | SandUpdate::KeyOnly => 0,
            SandUpdate::Whole => (w * h) as usize,
            SandUpdate::Region(r) => r.shade.area(),
        };
        let sand_rendered = sand_pixels > 0;
        if sand_rendered {
            splat_ms = t.elapsed().as_secs_f32() * 1e3;
            let rect = match update {
                SandUpdate::Region(r) => r.merged,
                _ => PixelRect::full(w as usize, h as usize),
            };
            self.upload_grain_layer(rect);
            self.globals.occlusion[2] = view.grains.radius_m.max(1e-4);
        }
        // Uniforms and vertices written now are visible to the submission below.
        self.gpu
            .queue
            .write_buffer(&self.globals_buffer, 0, bytemuck::bytes_of(&self.globals));
        self.upload_tool(view);

        let mut encoder = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("frame"),
            });
        match update {
            SandUpdate::Whole => self.encode_static(&mut encoder, None),
            SandUpdate::Region(r) => self.encode_static(&mut encoder, Some(r)),
            SandUpdate::Keep | SandUpdate::KeyOnly => {}
        }
        self.encode_frame(&mut encoder);
        // Copy the outputs into mappable buffers in the same submission.
        self.colour_readback
            .copy_from(&mut encoder, &self.out_colour.texture);
        if want_depth {
            self.depth_readback
                .copy_from(&mut encoder, &self.out_depth.texture);
        }
        let submission = self.gpu.queue.submit([encoder.finish()]);

        let mut rgb = RgbImage::new(w, h);
        let mut depth = want_depth.then(|| DepthImage::new(w, h));
        let row_rgb = 3 * w as usize;
        let row_depth = w as usize;
        let buffers: &[&ReadbackBuffer] = if want_depth {
            &[&self.colour_readback, &self.depth_readback]
        } else {
            &[&self.colour_readback]
        };
        readback::read_all(&self.gpu.device, submission, buffers, |buf, j, row| {
            if buf == 0 {
                let dst = &mut rgb.as_mut()[j * row_rgb..(j + 1) * row_rgb];
                for (d, s) in dst.chunks_exact_mut(3).zip(row.chunks_exact(4)) {
                    d.copy_from_slice(&s[..3]);
                }
            } else if let Some(depth) = depth.as_mut() {
                let dst = &mut depth.as_mut()[j * row_depth..(j + 1) * row_depth];
                for (d, s) in dst.iter_mut().zip(row.chunks_exact(4)) {
                    *d = f32::from_le_bytes([s[0], s[1], s[2], s[3]]);
                }
            }
        })?;
        let draw = effects::frame_draw(&self.config.effects, self.frame_index);
        effects::apply(
            &self.config.effects,
            &draw,
            &mut rgb,
            &mut self.effects_scratch,
        );

        if update != SandUpdate::Keep {
            self.cached.store(view);
            self.has_static = true;
        }
        self.stats = RenderStats {
            sand_rendered,
            grains_drawn: if sand_rendered {
                self.layer.drawn
            } else {
                self.stats.grains_drawn
            },
            grains_total: view.grains.centers_m.len(),
            frame_index: self.frame_index,
            splat_ms,
            sand_pixels,
        };
        self.frame_index = self.frame_index.wrapping_add(1);
        Ok((rgb, depth))
    }

    /// Uploads `rect` of the splatted layer (surface depth and packed grain data).
    fn upload_grain_layer(&self, rect: PixelRect) {
        let w = self.camera.width_px();
        let size = wgpu::Extent3d {
            width: (rect.u1 - rect.u0) as u32,
            height: (rect.v1 - rect.v0) as u32,
            depth_or_array_layers: 1,
        };
        // Uploads need no row padding (only buffer<->texture copies do): the rectangle is read
        // out of the whole row-major layer.
        let layout = wgpu::TexelCopyBufferLayout {
            offset: 4 * (rect.v0 as u64 * u64::from(w) + rect.u0 as u64),
            bytes_per_row: Some(4 * w),
            rows_per_image: Some(size.height),
        };
        for (texture, bytes) in [
            (
                &self.surface_depth.texture,
                bytemuck::cast_slice::<f32, u8>(&self.layer.depth_m),
            ),
            (
                &self.grain_packed.texture,
                bytemuck::cast_slice::<u32, u8>(&self.layer.packed),
            ),
        ] {
            self.gpu.queue.write_texture(
                wgpu::TexelCopyTextureInfo {
                    texture,
                    mip_level: 0,
                    origin: wgpu::Origin3d {
                        x: rect.u0 as u32,
                        y: rect.v0 as u32,
                        z: 0,
                    },
                    aspect: wgpu::TextureAspect::All,
                },
                bytes,
                layout,
                size,
            );
        }
    }

    fn upload_tool(&mut self, view: &SceneView<'_>) {
        self.tool_mesh.clear();
        geometry::tool_mesh(&mut self.tool_mesh, &view.tool, &self.config.appearance);
        if self.tool_mesh.len() > self.tool_capacity {
            // Grow the buffer (rare: more tool boxes than ever before).
            self.tool_capacity = self.tool_mesh.len().next_power_of_two();
            self.tool_vertices = self.gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("tool mesh"),
                size: (self.tool_capacity * size_of::<Vertex>()) as u64,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
        }
        if !self.tool_mesh.is_empty() {
            self.gpu.queue.write_buffer(
                &self.tool_vertices,
                0,
                bytemuck::cast_slice(&self.tool_mesh),
            );
        }
    }

    /// Rasterises the box and table into the geometry G-buffer and reads its depth back: the
    /// splat merges it with the grains' on the CPU, so the relief and lighting passes read one
    /// surface depth. Runs only when the sandbox changes.
    fn render_geometry(&mut self, sandbox: &SandboxView) -> Result<(), RenderError> {
        let table_half_size_m = self.globals.image[3];
        let mesh = geometry::sandbox_mesh(sandbox, &self.config.appearance, table_half_size_m);
        let queue = &self.gpu.queue;
        queue.write_buffer(&self.static_vertices, 0, bytemuck::cast_slice(&mesh));
        queue.write_buffer(&self.globals_buffer, 0, bytemuck::bytes_of(&self.globals));
        let mut encoder = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("geometry"),
            });
        let far = f64::from(self.globals.image[3]);
        // The box and table into the geometry G-buffer (cleared to "far" where nothing is).
        let far_colour = wgpu::Color {
            r: far,
            g: far,
            b: far,
            a: far,
        };
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("geometry pass"),
            color_attachments: &[
                attach(&self.geo_albedo.view, Some(wgpu::Color::TRANSPARENT)),
                attach(
                    &self.geo_normal.view,
                    Some(wgpu::Color {
                        r: 0.5,
                        g: 0.5,
                        b: 1.0,
                        a: 1.0,
                    }),
                ),
                attach(&self.geo_depth.view, Some(far_colour)),
            ],
            depth_stencil_attachment: Some(self.zbuf_attachment()),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_bind_group(0, &self.globals_group, &[]);
        pass.set_pipeline(&self.pipelines.geometry);
        pass.set_vertex_buffer(0, self.static_vertices.slice(..));
        pass.draw(0..STATIC_VERTICES as u32, 0..1);
        // The pass must end before the encoder records the copy.
        drop(pass);
        self.depth_readback
            .copy_from(&mut encoder, &self.geo_depth.texture);
        let submission = self.gpu.queue.submit([encoder.finish()]);
        let w = self.camera.width_px() as usize;
        let mut depth = vec![0.0f32; w * self.camera.height_px() as usize];
        readback::read_all(
            &self.gpu.device,
            submission,
            &[&self.depth_readback],
            |_, j, row| {
                for (d, s) in depth[j * w..(j + 1) * w]
                    .iter_mut()
                    .zip(row.chunks_exact(4))
                {
                    *d = f32::from_le_bytes([s[0], s[1], s[2], s[3]]);
                }
            },
        )?;
        self.geo_depth_cpu = depth;
        self.geometry_for = Some(*sandbox);
        Ok(())
    }

    /// Records the relief and shading passes: full-screen, or (`region`) scissored to its
    /// rectangles over the previous layer.
    fn encode_static(&self, encoder: &mut wgpu::CommandEncoder, region: Option<DirtyRegion>) {
        // Full-screen passes: the relief terms at an eighth of the resolution, then the light.
        let relief_clear = region.is_none().then_some(wgpu::Color::BLACK);
        for (label, pipeline, group, targets, scissor) in [
            (
                "relief",
                &self.pipelines.relief,
                &self.relief_group,
                vec![attach(&self.relief.view, relief_clear)],
                region.map(|r| r.relief),
            ),
            (
                "shade",
                &self.pipelines.shade,
                &self.shade_group,
                vec![attach(&self.static_colour.view, None)],
                region.map(|r| r.shade),
            ),
        ] {
            if scissor.is_some_and(|r| r.is_empty()) {
                continue;
            }
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some(label),
                color_attachments: &targets,
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &self.globals_group, &[]);
            pass.set_bind_group(1, group, &[]);
            if let Some(r) = scissor {
                pass.set_scissor_rect(
                    r.u0 as u32,
                    r.v0 as u32,
                    (r.u1 - r.u0) as u32,
                    (r.v1 - r.v0) as u32,
                );
            }
            pass.draw(0..3, 0..1);
        }
    }

    fn zbuf_attachment(&self) -> wgpu::RenderPassDepthStencilAttachment<'_> {
        wgpu::RenderPassDepthStencilAttachment {
            view: &self.zbuf.view,
            depth_ops: Some(wgpu::Operations {
                load: wgpu::LoadOp::Clear(1.0),
                // Only needed within the pass.
                store: wgpu::StoreOp::Discard,
            }),
            stencil_ops: None,
        }
    }

    fn encode_frame(&self, encoder: &mut wgpu::CommandEncoder) {
        // The cached static layer is the frame's background: a plain copy, no shader.
        let size = self.static_colour.texture.size();
        encoder.copy_texture_to_texture(whole(&self.static_colour), whole(&self.out_colour), size);
        encoder.copy_texture_to_texture(whole(&self.surface_depth), whole(&self.out_depth), size);
        if !self.tool_mesh.is_empty() {
            // The tool over it, hidden where the static layer is nearer (tested in the shader
            // against the surface depth; the depth buffer sorts the tool's own boxes).
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("tool"),
                color_attachments: &[
                    attach(&self.out_colour.view, None),
                    attach(&self.out_depth.view, None),
                ],
                depth_stencil_attachment: Some(self.zbuf_attachment()),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.pipelines.tool);
            pass.set_bind_group(0, &self.globals_group, &[]);
            pass.set_bind_group(1, &self.tool_group, &[]);
            pass.set_vertex_buffer(0, self.tool_vertices.slice(..));
            pass.draw(0..self.tool_mesh.len() as u32, 0..1);
        }
    }
}

/// All of a texture, as a copy source or destination.
fn whole(t: &Target) -> wgpu::TexelCopyTextureInfo<'_> {
    wgpu::TexelCopyTextureInfo {
        texture: &t.texture,
        mip_level: 0,
        origin: wgpu::Origin3d::ZERO,
        aspect: wgpu::TextureAspect::All,
    }
}

/// A colour attachment, cleared to `clear` or (`None`) loaded: full-screen passes overwrite
/// every pixel, and the tool pass draws over the copied static layer.
fn attach(
    view: &wgpu::TextureView,
    clear: Option<wgpu::Color>,
) -> Option<wgpu::RenderPassColorAttachment<'_>> {
    Some(wgpu::RenderPassColorAttachment {
        view,
        depth_slice: None,
        resolve_target: None,
        ops: wgpu::Operations {
            load: clear.map_or(wgpu::LoadOp::Load, wgpu::LoadOp::Clear),
            store: wgpu::StoreOp::Store,
        },
    })
}

fn finite(v: &[f32]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Refuses views the renderer cannot draw meaningfully.
fn validate(view: &SceneView<'_>) -> Result<(), RenderError> {
    let g = &view.grains;
    if g.albedo.len() != g.centers_m.len() {
        return Err(invalid_view(
            "grains.albedo",
            format!("{} values for {} grains", g.albedo.len(), g.centers_m.len()),
        ));
    }
    if !g.loose.is_empty() && g.loose.len() != g.centers_m.len() {
        return Err(invalid_view(
            "grains.loose",
            format!(
                "{} flags for {} grains (empty: none loose)",
                g.loose.len(),
                g.centers_m.len()
            ),
        ));
    }
    let radius_ok = g.radius_m.is_finite() && g.radius_m > 0.0;
    if !g.centers_m.is_empty() && !radius_ok {
        return Err(invalid_view(
            "grains.radius_m",
            format!("{} must be > 0", g.radius_m),
        ));
    }
    if let Some(i) = g.centers_m.iter().position(|c| !finite(c)) {
        return Err(invalid_view(
            "grains.centers_m",
            format!("grain {i} is at {:?}", g.centers_m[i]),
        ));
    }
    if let Some(i) = g.albedo.iter().position(|a| !(a.is_finite() && *a >= 0.0)) {
        return Err(invalid_view(
            "grains.albedo",
            format!("grain {i} has albedo {}", g.albedo[i]),
        ));
    }
    let sb = &view.sandbox;
    if !(finite(&sb.inner_size_m) && sb.inner_size_m.iter().all(|s| *s > 0.0)) {
        return Err(invalid_view(
            "sandbox.inner_size_m",
            format!("{:?} must be > 0", sb.inner_size_m),
        ));
    }
    if !(sb.wall_height_m.is_finite()
        && sb.wall_height_m >= 0.0
        && sb.wall_thickness_m.is_finite()
        && sb.wall_thickness_m >= 0.0)
    {
        return Err(invalid_view(
            "sandbox",
            "wall height and thickness must be finite and >= 0",
        ));
    }
    for (i, b) in view.tool.iter().enumerate() {
        let q = b.rotation_xyzw;
        let norm2: f32 = q.iter().map(|v| v * v).sum();
        let ok = finite(&b.center_m) && finite(&b.half_extents_m) && finite(&q);
        if !(ok && (0.25..4.0).contains(&norm2)) {
            return Err(invalid_view(
                &format!("tool[{i}]"),
                "centre, half extents and rotation must be finite, rotation a unit quaternion",
            ));
        }
    }
    Ok(())
}
