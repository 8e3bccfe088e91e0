//! Shader modules, bind group layouts and the render pipelines.

use super::geometry::Vertex;

const COMMON_WGSL: &str = include_str!("shaders/common.wgsl");
const GEOMETRY_WGSL: &str = include_str!("shaders/geometry.wgsl");
const RELIEF_WGSL: &str = include_str!("shaders/relief.wgsl");
const SHADE_WGSL: &str = include_str!("shaders/shade.wgsl");
const FRAME_WGSL: &str = include_str!("shaders/frame.wgsl");

/// Rasterised geometry's albedo and world normal (`xyz * 0.5 + 0.5`).
pub(crate) const GEO_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
/// Z-depth in metres (surface, geometry, output).
pub(crate) const DEPTH_M_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Float;
/// Lit colours (static layer and output), camera output space.
pub(crate) const COLOUR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
/// The hardware depth buffer.
pub(crate) const ZBUF_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// The splatted grains' packed normal, occlusion and albedo.
pub(crate) const GRAIN_PACKED_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
/// The reduced-resolution relief terms (occlusion, shadow, slope u, slope v): filterable.
pub(crate) const RELIEF_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
/// Full-resolution pixels per relief texel, along each axis.
pub(crate) const RELIEF_STEP_PX: u32 = 8;

pub(crate) struct Pipelines {
    pub globals_layout: wgpu::BindGroupLayout,
    pub shade_layout: wgpu::BindGroupLayout,
    pub one_texture_layout: wgpu::BindGroupLayout,
    pub geometry: wgpu::RenderPipeline,
    pub relief: wgpu::RenderPipeline,
    pub shade: wgpu::RenderPipeline,
    pub tool: wgpu::RenderPipeline,
}

/// A texture read with `textureLoad` only: no sampler, so 32-bit float textures are fine.
fn unfiltered(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Texture {
            sample_type: wgpu::TextureSampleType::Float { filterable: false },
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        },
        count: None,
    }
}

fn layout_of(
    device: &wgpu::Device,
    entries: &[wgpu::BindGroupLayoutEntry],
    label: &str,
) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(label),
        entries,
    })
}

fn module(device: &wgpu::Device, label: &str, source: &str) -> wgpu::ShaderModule {
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(format!("{COMMON_WGSL}\n{source}").into()),
    })
}

fn targets(formats: &[wgpu::TextureFormat]) -> Vec<Option<wgpu::ColorTargetState>> {
    formats
        .iter()
        .map(|&format| {
            Some(wgpu::ColorTargetState {
                format,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            })
        })
        .collect()
}

fn depth(write: bool, compare: wgpu::CompareFunction) -> Option<wgpu::DepthStencilState> {
    Some(wgpu::DepthStencilState {
        format: ZBUF_FORMAT,
        depth_write_enabled: Some(write),
        depth_compare: Some(compare),
        stencil: wgpu::StencilState::default(),
        bias: wgpu::DepthBiasState::default(),
    })
}

struct PipelineSpec<'a> {
    label: &'a str,
    module: &'a wgpu::ShaderModule,
    layout: &'a wgpu::PipelineLayout,
    vertex_entry: &'a str,
    with_vertices: bool,
    fragment_entry: &'a str,
    targets: &'a [wgpu::TextureFormat],
    depth: Option<wgpu::DepthStencilState>,
}

fn pipeline(device: &wgpu::Device, s: PipelineSpec<'_>) -> wgpu::RenderPipeline {
    let buffers = [Some(Vertex::layout())];
    let targets = targets(s.targets);
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(s.label),
        layout: Some(s.layout),
        vertex: wgpu::VertexState {
            module: s.module,
            entry_point: Some(s.vertex_entry),
            compilation_options: Default::default(),
            buffers: if s.with_vertices { &buffers } else { &[] },
        },
        primitive: wgpu::PrimitiveState {
            topology: wgpu::PrimitiveTopology::TriangleList,
            // Boxes are closed and few: no culling, so winding never matters.
            cull_mode: None,
            ..Default::default()
        },
        depth_stencil: s.depth,
        multisample: wgpu::MultisampleState::default(),
        fragment: Some(wgpu::FragmentState {
            module: s.module,
            entry_point: Some(s.fragment_entry),
            compilation_options: Default::default(),
            targets: &targets,
        }),
        multiview_mask: None,
        cache: None,
    })
}

impl Pipelines {
    pub fn new(device: &wgpu::Device) -> Pipelines {
        let globals_layout = layout_of(
            device,
            &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX | wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
            "globals",
        );
        let shade_layout = layout_of(
            device,
            &[
                unfiltered(0),
                unfiltered(1),
                unfiltered(2),
                // The relief texture is sampled bilinearly from an eighth of the resolution.
                wgpu::BindGroupLayoutEntry {
                    binding: 3,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 4,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
            "shade inputs",
        );
        let one_texture_layout = layout_of(device, &[unfiltered(0)], "one texture");
        let layout = |label: &str, groups: &[&wgpu::BindGroupLayout]| {
            let groups: Vec<_> = groups.iter().map(|g| Some(*g)).collect();
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(label),
                bind_group_layouts: &groups,
                immediate_size: 0,
            })
        };
        let globals_only = layout("globals", &[&globals_layout]);
        let shade_pl = layout("shade", &[&globals_layout, &shade_layout]);
        let one_texture_pl = layout(
            "globals + one texture",
            &[&globals_layout, &one_texture_layout],
        );
        let geometry = module(device, "geometry.wgsl", GEOMETRY_WGSL);
        let relief = module(device, "relief.wgsl", RELIEF_WGSL);
        let shade = module(device, "shade.wgsl", SHADE_WGSL);
        let frame = module(device, "frame.wgsl", FRAME_WGSL);
        let out_targets = [COLOUR_FORMAT, DEPTH_M_FORMAT];
        Pipelines {
            geometry: pipeline(
                device,
                PipelineSpec {
                    label: "box -> G-buffer",
                    module: &geometry,
                    layout: &globals_only,
                    vertex_entry: "vs_geometry",
                    with_vertices: true,
                    fragment_entry: "fs_geometry",
                    targets: &[GEO_FORMAT, GEO_FORMAT, DEPTH_M_FORMAT],
                    depth: depth(true, wgpu::CompareFunction::Less),
                },
            ),
            relief: pipeline(
                device,
                PipelineSpec {
                    label: "relief",
                    module: &relief,
                    layout: &one_texture_pl,
                    vertex_entry: "vs_fullscreen",
                    with_vertices: false,
                    fragment_entry: "fs_relief",
                    targets: &[RELIEF_FORMAT],
                    depth: None,
                },
            ),
            shade: pipeline(
                device,
                PipelineSpec {
                    label: "shade",
                    module: &shade,
                    layout: &shade_pl,
                    vertex_entry: "vs_fullscreen",
                    with_vertices: false,
                    fragment_entry: "fs_shade",
                    targets: &[COLOUR_FORMAT],
                    depth: None,
                },
            ),
            tool: pipeline(
                device,
                PipelineSpec {
                    label: "tool",
                    module: &frame,
                    layout: &one_texture_pl,
                    vertex_entry: "vs_geometry",
                    with_vertices: true,
                    fragment_entry: "fs_tool",
                    targets: &out_targets,
                    depth: depth(true, wgpu::CompareFunction::Less),
                },
            ),
            globals_layout,
            shade_layout,
            one_texture_layout,
        }
    }
}
