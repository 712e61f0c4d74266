//! Multiview rendering with five point lights, hard shadows and a G-buffer.
//!
//! The scene follows the thesis' set-up (METHOD.md): a perspective camera on the +z axis looking at the
//! origin with +y up, a black background, a diffuse grey material, five point lights in a half dome.
//! The *shape* rotates from view to view while camera and lights stay; we trace the fixed mesh with the
//! camera and lights rotated by the inverse, so one acceleration structure serves every view and the
//! G-buffer's face ids and barycentrics refer to the input mesh directly.

use rayon::prelude::*;

use crate::{build_tracer, Backend, Hit, Ray, RenderError, Tracer};

pub type Mat3 = [[f32; 3]; 3];

/// Identity rotation.
pub const IDENTITY: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// Rotation by `deg` degrees about the y axis.
pub fn rot_y(deg: f32) -> Mat3 {
    let (s, c) = deg.to_radians().sin_cos();
    [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
}

/// Rotation by `deg` degrees about the z axis.
pub fn rot_z(deg: f32) -> Mat3 {
    let (s, c) = deg.to_radians().sin_cos();
    [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
}

/// Rotation by `deg` degrees about the x axis.
pub fn rot_x(deg: f32) -> Mat3 {
    let (s, c) = deg.to_radians().sin_cos();
    [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
}

pub fn matmul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    r
}

pub fn transpose(a: &Mat3) -> Mat3 {
    [[a[0][0], a[1][0], a[2][0]], [a[0][1], a[1][1], a[2][1]], [a[0][2], a[1][2], a[2][2]]]
}

pub fn apply(a: &Mat3, v: [f32; 3]) -> [f32; 3] {
    [0, 1, 2].map(|i| a[i][0] * v[0] + a[i][1] * v[1] + a[i][2] * v[2])
}

/// One view: the rotation applied to the shape (world = R · mesh).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    pub rotation: Mat3,
    /// Heading about y and tilt about z in degrees, when the view comes from a standard set.
    pub phi: f32,
    pub theta: f32,
}

impl View {
    /// The shape rotated about y by `phi`, then about z by `theta` (degrees), as the reference does.
    pub fn from_angles(phi: f32, theta: f32) -> Self {
        View { rotation: matmul(&rot_z(theta), &rot_y(phi)), phi, theta }
    }
}

/// `n` headings about the up axis (the alignment set: 12 steps of 30°).
pub fn alignment_views(n: usize) -> Vec<View> {
    (0..n).map(|i| View::from_angles(360.0 * i as f32 / n as f32, 0.0)).collect()
}

/// `n_phi` headings × `n_theta` tilts with θ = linspace(−90°, 90°, n_theta, endpoint excluded)
/// (the matching set: 20 × 10 = 200 views).
pub fn matching_views(n_phi: usize, n_theta: usize) -> Vec<View> {
    let mut v = Vec::with_capacity(n_phi * n_theta);
    for i in 0..n_phi {
        for j in 0..n_theta {
            let theta = -90.0 + 180.0 * j as f32 / n_theta as f32;
            v.push(View::from_angles(360.0 * i as f32 / n_phi as f32, theta));
        }
    }
    v
}

/// Light colours.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum LightColors {
    /// Red, blue, green, yellow, white, as the thesis describes.
    #[default]
    Colored,
    /// All white, as the reference code (silently) used.
    White,
}

/// The five light positions of the reference, in world coordinates.
pub const LIGHT_POSITIONS: [[f32; 3]; 5] =
    [[-0.5, 3.0, 0.5], [0.5, -1.0, 0.5], [1.0, 1.0, 1.0], [-1.0, 1.0, 1.0], [0.0, 1.5, 0.0]];

/// Radiant intensity of each light (the reference's white lights have intensity 4).
pub const LIGHT_INTENSITY: f32 = 4.0;

impl LightColors {
    pub fn colors(self) -> [[f32; 3]; 5] {
        match self {
            LightColors::Colored => {
                [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [1.0, 1.0, 1.0]]
            }
            LightColors::White => [[1.0; 3]; 5],
        }
    }
}

/// How the field of view is chosen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Fov {
    /// Full horizontal (= vertical) field of view in degrees.
    Degrees(f32),
    /// The smallest fov that shows the mesh's bounding sphere (about the origin) in every view, with a
    /// margin (0.05 = 5% of the half-width). The reference's fixed 4.5° at distance 15 crops a
    /// unit-box shape whose corners are farther than 0.59 from the centre.
    FitSphere { margin: f32 },
}

/// Render settings. Defaults: 448², camera at distance 15, fov fitted to the shape, coloured lights,
/// shadows, 4 samples a pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderSettings {
    pub size: u32,
    pub distance: f32,
    pub fov: Fov,
    pub lights: LightColors,
    pub shadows: bool,
    /// Samples per pixel (jittered on a √spp × √spp grid when a square; else random jitter).
    pub spp: u32,
    /// Diffuse albedo of the grey material.
    pub albedo: f32,
    pub backend: Backend,
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            size: 448,
            distance: 15.0,
            fov: Fov::FitSphere { margin: 0.05 },
            lights: LightColors::Colored,
            shadows: true,
            spp: 4,
            albedo: 0.5,
            backend: Backend::Embree,
        }
    }
}

/// Per-pixel surface data of one view, from the ray through each pixel's centre.
#[derive(Clone, Debug, PartialEq)]
pub struct GBuffer {
    pub size: u32,
    /// Hit face per pixel (row-major, top row first), `NO_FACE` for background.
    pub face: Vec<u32>,
    /// Barycentric coordinates of the hit point in `face`.
    pub bary: Vec<[f32; 3]>,
    /// Distance along the (unit) view ray; infinity for background.
    pub depth: Vec<f32>,
    /// Geometric (face) normal in world (camera) coordinates, as the face is wound; zero for background.
    pub normal: Vec<[f32; 3]>,
}

pub const NO_FACE: u32 = u32::MAX;

impl GBuffer {
    /// The surface point under pixel (x, y): face and barycentrics of the input mesh.
    pub fn lift(&self, x: u32, y: u32) -> Option<(u32, [f32; 3])> {
        if x >= self.size || y >= self.size {
            return None;
        }
        let i = (y * self.size + x) as usize;
        (self.face[i] != NO_FACE).then(|| (self.face[i], self.bary[i]))
    }

    /// Fraction of pixels covered by the shape.
    pub fn coverage(&self) -> f64 {
        self.face.iter().filter(|&&f| f != NO_FACE).count() as f64 / self.face.len() as f64
    }
}

/// One rendered view: tone-mapped RGB (gamma 1/2.2 after dividing by the image maximum) and G-buffer.
#[derive(Clone, Debug)]
pub struct RenderedView {
    pub view: View,
    pub rgb: Vec<[u8; 3]>,
    pub gbuffer: GBuffer,
}

/// A renderer over one mesh: the acceleration structure and shading data, built once for all views.
pub struct Renderer {
    tracer: Box<dyn Tracer>,
    vertices: Vec<[f32; 3]>,
    faces: Vec<[u32; 3]>,
    vertex_normals: Vec<[f32; 3]>,
    settings: RenderSettings,
    /// tan(fov / 2).
    tan_half: f32,
}

fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn normalize(a: [f32; 3]) -> [f32; 3] {
    let n = dot(a, a).sqrt();
    if n > 0.0 {
        [a[0] / n, a[1] / n, a[2] / n]
    } else {
        [0.0; 3]
    }
}

/// A small deterministic hash → [0, 1) (PCG-style), for reproducible pixel jitter.
fn hash01(mut x: u32) -> f32 {
    x = x.wrapping_mul(747796405).wrapping_add(2891336453);
    let w = ((x >> ((x >> 28) + 4)) ^ x).wrapping_mul(277803737);
    ((w >> 22) ^ w) as f32 / 4294967296.0
}

impl Renderer {
    /// Build the renderer. `vertices`/`faces` are the mesh as it should appear in the identity view
    /// (typically normalized to a unit bounding box centred at the origin).
    pub fn new(vertices: &[[f32; 3]], faces: &[[u32; 3]], settings: RenderSettings) -> Result<Self, RenderError> {
        if settings.size == 0 || settings.spp == 0 {
            return Err(RenderError::Settings("size and spp must be positive".into()));
        }
        if !(settings.distance > 0.0) {
            return Err(RenderError::Settings("camera distance must be positive".into()));
        }
        let tracer = build_tracer(settings.backend, vertices, faces)?;
        let mut vn = vec![[0.0f32; 3]; vertices.len()];
        for f in faces {
            let [a, b, c] = f.map(|i| vertices[i as usize]);
            let n = cross(sub(b, a), sub(c, a));
            for &i in f {
                let v = &mut vn[i as usize];
                *v = [v[0] + n[0], v[1] + n[1], v[2] + n[2]];
            }
        }
        let vertex_normals = vn.into_iter().map(normalize).collect();
        let tan_half = match settings.fov {
            Fov::Degrees(d) => {
                if !(d > 0.0 && d < 180.0) {
                    return Err(RenderError::Settings(format!("fov {d}° is not in (0°, 180°)")));
                }
                (d.to_radians() / 2.0).tan()
            }
            Fov::FitSphere { margin } => {
                let r = vertices.iter().map(|v| dot(*v, *v).sqrt()).fold(0.0f32, f32::max);
                if r >= settings.distance {
                    return Err(RenderError::Settings(format!(
                        "the shape (radius {r}) reaches the camera at distance {}",
                        settings.distance
                    )));
                }
                // The sphere's silhouette half-angle is asin(r / d).
                let half = (r / settings.distance).asin();
                half.tan() * (1.0 + margin)
            }
        };
        Ok(Renderer { tracer, vertices: vertices.to_vec(), faces: faces.to_vec(), vertex_normals, settings, tan_half })
    }

    pub fn settings(&self) -> &RenderSettings {
        &self.settings
    }

    /// Full field of view in degrees actually used.
    pub fn fov_degrees(&self) -> f32 {
        2.0 * self.tan_half.atan().to_degrees()
    }

    /// Camera position in world coordinates.
    pub fn camera(&self) -> [f32; 3] {
        [0.0, 0.0, self.settings.distance]
    }

    /// World-space direction (unit) of the ray through image position (px, py) in pixels
    /// (continuous; pixel centres at +0.5).
    pub fn ray_dir(&self, px: f32, py: f32) -> [f32; 3] {
        let s = self.settings.size as f32;
        let x = (2.0 * px / s - 1.0) * self.tan_half;
        let y = (1.0 - 2.0 * py / s) * self.tan_half;
        normalize([x, y, -1.0])
    }

    /// Project a world point to continuous pixel coordinates.
    pub fn project(&self, p: [f32; 3]) -> [f32; 2] {
        let s = self.settings.size as f32;
        let dz = self.settings.distance - p[2];
        let x = p[0] / dz / self.tan_half;
        let y = p[1] / dz / self.tan_half;
        [(x + 1.0) * s / 2.0, (1.0 - y) * s / 2.0]
    }

    /// Trace the pixel-centre rays of a view: the G-buffer.
    pub fn gbuffer(&self, view: &View) -> GBuffer {
        let n = (self.settings.size * self.settings.size) as usize;
        let mut rays = Vec::with_capacity(n);
        self.primary_rays(view, 1, &mut rays);
        let mut hits = vec![None; n];
        self.tracer.intersect(&rays, &mut hits);
        self.gbuffer_from(view, &hits)
    }

    fn gbuffer_from(&self, view: &View, hits: &[Option<Hit>]) -> GBuffer {
        let n = hits.len();
        let mut g = GBuffer {
            size: self.settings.size,
            face: vec![NO_FACE; n],
            bary: vec![[0.0; 3]; n],
            depth: vec![f32::INFINITY; n],
            normal: vec![[0.0; 3]; n],
        };
        for (i, h) in hits.iter().enumerate() {
            if let Some(h) = h {
                g.face[i] = h.face;
                g.bary[i] = h.bary;
                g.depth[i] = h.t;
                g.normal[i] = apply(&view.rotation, self.geometric_normal(h));
            }
        }
        g
    }

    /// Unit geometric normal of the hit face in mesh coordinates (its winding's orientation).
    fn geometric_normal(&self, h: &Hit) -> [f32; 3] {
        let [a, b, c] = self.faces[h.face as usize].map(|i| self.vertices[i as usize]);
        normalize(cross(sub(b, a), sub(c, a)))
    }

    /// Interpolated vertex normal at a hit, in mesh coordinates.
    fn shading_normal(&self, h: &Hit) -> [f32; 3] {
        let f = self.faces[h.face as usize];
        let mut n = [0.0f32; 3];
        for k in 0..3 {
            let vn = self.vertex_normals[f[k] as usize];
            for c in 0..3 {
                n[c] += h.bary[k] * vn[c];
            }
        }
        normalize(n)
    }

    /// Rays in *mesh* coordinates for `spp` samples of every pixel (pixel-major: all samples of pixel 0,
    /// then pixel 1, ...). With spp = 1 the ray goes through the pixel centre.
    fn primary_rays(&self, view: &View, spp: u32, out: &mut Vec<Ray>) {
        let inv = transpose(&view.rotation);
        let size = self.settings.size;
        let origin = apply(&inv, self.camera());
        let grid = (spp as f32).sqrt() as u32;
        let stratified = grid * grid == spp;
        out.clear();
        out.resize((size * size * spp) as usize, Ray::new([0.0; 3], [0.0; 3]));
        out.par_chunks_mut((size * spp) as usize).enumerate().for_each(|(y, row)| {
            for x in 0..size {
                for s in 0..spp {
                    let (jx, jy) = if spp == 1 {
                        (0.5, 0.5)
                    } else {
                        let seed = ((y as u32 * size + x) * spp + s).wrapping_mul(2);
                        let (u, v) = (hash01(seed), hash01(seed + 1));
                        if stratified {
                            (((s % grid) as f32 + u) / grid as f32, ((s / grid) as f32 + v) / grid as f32)
                        } else {
                            (u, v)
                        }
                    };
                    let d = self.ray_dir(x as f32 + jx, y as f32 + jy);
                    row[(x * spp + s) as usize] = Ray::new(origin, apply(&inv, d));
                }
            }
        });
    }

    /// Render one view.
    pub fn render(&self, view: &View) -> RenderedView {
        let mut scratch = Scratch::default();
        self.render_with(view, &mut scratch)
    }

    /// Render one view reusing `scratch` buffers (no allocation after the first view of a size).
    pub fn render_with(&self, view: &View, scratch: &mut Scratch) -> RenderedView {
        let size = self.settings.size;
        let spp = self.settings.spp;
        let npix = (size * size) as usize;
        let inv = transpose(&view.rotation);
        let albedo = self.settings.albedo / std::f32::consts::PI;
        let colors = self.settings.lights.colors();
        let lights_mesh: [[f32; 3]; 5] = LIGHT_POSITIONS.map(|p| apply(&inv, p));

        // Centre rays for the G-buffer.
        self.primary_rays(view, 1, &mut scratch.rays);
        scratch.hits.clear();
        scratch.hits.resize(npix, None);
        self.tracer.intersect(&scratch.rays, &mut scratch.hits);
        let gbuffer = self.gbuffer_from(view, &scratch.hits);

        // Jittered rays for the image.
        self.primary_rays(view, spp, &mut scratch.rays);
        let nr = scratch.rays.len();
        scratch.hits.clear();
        scratch.hits.resize(nr, None);
        self.tracer.intersect(&scratch.rays, &mut scratch.hits);

        // Shadow rays: 5 per hit sample (a far-away dummy ray for misses keeps the indexing flat).
        if self.settings.shadows {
            scratch.shadow.clear();
            scratch.shadow.resize(nr * 5, Ray { origin: [0.0; 3], dir: [0.0, 0.0, 1.0], tnear: 0.0, tfar: 0.0 });
            let rays = &scratch.rays;
            let hits = &scratch.hits;
            scratch.shadow.par_chunks_mut(5 * 1024).enumerate().for_each(|(c, chunk)| {
                for (k, group) in chunk.chunks_mut(5).enumerate() {
                    let i = c * 1024 + k;
                    if let Some(h) = &hits[i] {
                        let r = &rays[i];
                        let p = [0, 1, 2].map(|a| r.origin[a] + h.t * r.dir[a]);
                        let n = self.facing_normal(h, r.dir);
                        let eps = 1e-4 * self.settings.distance;
                        let o = [0, 1, 2].map(|a| p[a] + eps * n[a]);
                        for (l, s) in group.iter_mut().enumerate() {
                            let d = sub(lights_mesh[l], o);
                            *s = Ray { origin: o, dir: d, tnear: 0.0, tfar: 1.0 - 1e-4 };
                        }
                    }
                }
            });
            scratch.occluded.clear();
            scratch.occluded.resize(nr * 5, false);
            self.tracer.occluded(&scratch.shadow, &mut scratch.occluded);
        }

        // Shade and average samples per pixel.
        scratch.radiance.clear();
        scratch.radiance.resize(npix, [0.0; 3]);
        let (rays, hits, occ, shadows) = (&scratch.rays, &scratch.hits, &scratch.occluded, self.settings.shadows);
        scratch.radiance.par_iter_mut().enumerate().for_each(|(px, out)| {
            let mut acc = [0.0f32; 3];
            for s in 0..spp as usize {
                let i = px * spp as usize + s;
                let Some(h) = &hits[i] else { continue };
                let r = &rays[i];
                let p = [0, 1, 2].map(|a| r.origin[a] + h.t * r.dir[a]);
                let n = self.facing_normal(h, r.dir);
                for l in 0..5 {
                    if shadows && occ[i * 5 + l] {
                        continue;
                    }
                    let d = sub(lights_mesh[l], p);
                    let r2 = dot(d, d);
                    let cos = dot(n, d) / r2.sqrt();
                    if cos > 0.0 {
                        let e = LIGHT_INTENSITY * cos / r2 * albedo;
                        for c in 0..3 {
                            acc[c] += e * colors[l][c];
                        }
                    }
                }
            }
            *out = acc.map(|a| a / spp as f32);
        });
        let max = scratch.radiance.iter().flat_map(|c| c.iter().copied()).fold(0.0f32, f32::max);
        let scale = if max > 0.0 { 1.0 / max } else { 0.0 };
        let rgb = scratch
            .radiance
            .iter()
            .map(|c| c.map(|v| ((v * scale).powf(1.0 / 2.2) * 255.0 + 0.5).clamp(0.0, 255.0) as u8))
            .collect();
        RenderedView { view: *view, rgb, gbuffer }
    }

    /// Shading normal turned towards the viewer (two-sided shading: inconsistently oriented inputs
    /// still render lit rather than black).
    fn facing_normal(&self, h: &Hit, dir: [f32; 3]) -> [f32; 3] {
        let n = self.shading_normal(h);
        if dot(n, dir) > 0.0 {
            [-n[0], -n[1], -n[2]]
        } else {
            n
        }
    }

    /// Render many views in order, calling `progress` after each.
    pub fn render_all(&self, views: &[View], mut progress: impl FnMut(usize)) -> Vec<RenderedView> {
        let mut scratch = Scratch::default();
        views
            .iter()
            .enumerate()
            .map(|(i, v)| {
                let r = self.render_with(v, &mut scratch);
                progress(i + 1);
                r
            })
            .collect()
    }

    pub fn tracer(&self) -> &dyn Tracer {
        self.tracer.as_ref()
    }

    pub fn vertices(&self) -> &[[f32; 3]] {
        &self.vertices
    }
}

/// Reusable buffers for [`Renderer::render_with`].
#[derive(Default)]
pub struct Scratch {
    rays: Vec<Ray>,
    hits: Vec<Option<Hit>>,
    shadow: Vec<Ray>,
    occluded: Vec<bool>,
    radiance: Vec<[f32; 3]>,
}
