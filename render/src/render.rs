//! Multiview rendering with five point lights, hard shadows and a G-buffer.
//!
//! The scene follows the thesis' set-up (METHOD.md): a perspective camera on the +z axis looking at the
//! origin with +y up, a black background, a diffuse grey material, five point lights in a half dome.
//! The *shape* rotates from view to view while camera and lights stay; we trace the fixed mesh with the
//! camera and lights rotated by the inverse, so one acceleration structure serves every view and the
//! G-buffer's face ids and barycentrics refer to the input mesh directly.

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
    [
        [a[0][0], a[1][0], a[2][0]],
        [a[0][1], a[1][1], a[2][1]],
        [a[0][2], a[1][2], a[2][2]],
    ]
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
        View {
            rotation: matmul(&rot_z(theta), &rot_y(phi)),
            phi,
            theta,
        }
    }
}

/// `n` headings about the up axis (the alignment set: 12 steps of 30°).
pub fn alignment_views(n: usize) -> Vec<View> {
    (0..n)
        .map(|i| View::from_angles(360.0 * i as f32 / n as f32, 0.0))
        .collect()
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
pub const LIGHT_POSITIONS: [[f32; 3]; 5] = [
    [-0.5, 3.0, 0.5],
    [0.5, -1.0, 0.5],
    [1.0, 1.0, 1.0],
    [-1.0, 1.0, 1.0],
    [0.0, 1.5, 0.0],
];

/// Radiant intensity of each light (the reference's white lights have intensity 4).
pub const LIGHT_INTENSITY: f32 = 4.0;

impl LightColors {
    pub fn colors(self) -> [[f32; 3]; 5] {
        match self {
            LightColors::Colored => [
                [1.0, 0.0, 0.0],
                [0.0, 0.0, 1.0],
                [0.0, 1.0, 0.0],
                [1.0, 1.0, 0.0],
                [1.0, 1.0, 1.0],
            ],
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

/// The full field of view (degrees) that [`Fov::FitSphere`] gives for `vertices` seen from `distance`:
/// the bounding sphere about the origin fits every view, with `margin` of the half-width to spare.
pub fn fitted_fov_degrees(
    vertices: &[[f32; 3]],
    distance: f32,
    margin: f32,
) -> Result<f32, RenderError> {
    let r = vertices
        .iter()
        .map(|v| dot(*v, *v).sqrt())
        .fold(0.0f32, f32::max);
    fov_for_radius(r, distance, margin)
}

/// The field of view (degrees) that fits a sphere of radius `r` about the origin, seen from
/// `distance`, with `margin` (a fraction of the half-extent) around it.
pub fn fov_for_radius(r: f32, distance: f32, margin: f32) -> Result<f32, RenderError> {
    if r >= distance {
        return Err(RenderError::Settings(format!(
            "the shape (radius {r}) reaches the camera at distance {distance}"
        )));
    }
    // The sphere's silhouette half-angle is asin(r / d).
    let half = (r / distance).asin();
    Ok(2.0 * (half.tan() * (1.0 + margin)).atan().to_degrees())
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
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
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
    pub fn new(
        vertices: &[[f32; 3]],
        faces: &[[u32; 3]],
        settings: RenderSettings,
    ) -> Result<Self, RenderError> {
        if settings.size == 0 || settings.spp == 0 {
            return Err(RenderError::Settings(
                "size and spp must be positive".into(),
            ));
        }
        if settings.distance.is_nan() || settings.distance <= 0.0 {
            return Err(RenderError::Settings(
                "camera distance must be positive".into(),
            ));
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
                if d.is_nan() || d <= 0.0 || d >= 180.0 {
                    return Err(RenderError::Settings(format!(
                        "fov {d}° is not in (0°, 180°)"
                    )));
                }
                (d.to_radians() / 2.0).tan()
            }
            Fov::FitSphere { margin } => {
                (fitted_fov_degrees(vertices, settings.distance, margin)?.to_radians() / 2.0).tan()
            }
        };
        Ok(Renderer {
            tracer,
            vertices: vertices.to_vec(),
            faces: faces.to_vec(),
            vertex_normals,
            settings,
            tan_half,
        })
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
        self.primary_rays(view, &mut rays);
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

    /// Pixel-centre rays in *mesh* coordinates, row-major.
    fn primary_rays(&self, view: &View, out: &mut Vec<Ray>) {
        let inv = transpose(&view.rotation);
        let size = self.settings.size;
        let origin = apply(&inv, self.camera());
        let s = size as f32;
        // Camera-space direction (x·tan, y·tan, −1) rotated into mesh space, normalised per ray.
        let (ax, ay, az) = (
            [inv[0][0], inv[1][0], inv[2][0]],
            [inv[0][1], inv[1][1], inv[2][1]],
            [inv[0][2], inv[1][2], inv[2][2]],
        );
        out.clear();
        out.reserve(size as usize * size as usize);
        for y in 0..size {
            let cy = (1.0 - 2.0 * (y as f32 + 0.5) / s) * self.tan_half;
            for x in 0..size {
                let cx = (2.0 * (x as f32 + 0.5) / s - 1.0) * self.tan_half;
                let d = [0, 1, 2].map(|k| ax[k] * cx + ay[k] * cy - az[k]);
                out.push(Ray::new(origin, normalize(d)));
            }
        }
    }

    /// Render one view.
    pub fn render(&self, view: &View) -> RenderedView {
        let mut scratch = Scratch::default();
        self.render_with(view, &mut scratch)
    }

    /// Render one view reusing `scratch` buffers (no allocation after the first view of a size).
    ///
    /// Every pixel is shaded at its centre (the G-buffer ray); pixels on a silhouette or a depth
    /// discontinuity (where aliasing shows) get `spp − 1` more jittered samples. Shadow rays are cast
    /// only from hit samples towards lights on the lit side.
    pub fn render_with(&self, view: &View, scratch: &mut Scratch) -> RenderedView {
        let size = self.settings.size;
        let spp = self.settings.spp;
        let npix = (size * size) as usize;
        let inv = transpose(&view.rotation);
        let albedo = self.settings.albedo / std::f32::consts::PI;
        let colors = self.settings.lights.colors();
        let lights_mesh: [[f32; 3]; 5] = LIGHT_POSITIONS.map(|p| apply(&inv, p));
        let origin = apply(&inv, self.camera());

        // 1. Centre rays: the G-buffer, and the first sample of every pixel.
        self.primary_rays(view, &mut scratch.rays);
        scratch.hits.clear();
        scratch.hits.resize(npix, None);
        scratch.trace_secs = 0.0;
        let t = std::time::Instant::now();
        self.tracer.intersect(&scratch.rays, &mut scratch.hits);
        scratch.trace_secs += t.elapsed().as_secs_f64();
        let gbuffer = self.gbuffer_from(view, &scratch.hits);
        scratch.sample_pixel.clear();
        scratch.sample_pixel.extend(0..npix as u32);

        // 2. Extra jittered samples on edge pixels.
        if spp > 1 {
            let depth_jump = 0.02 * self.settings.distance.min(1.0);
            let edge = |x: u32, y: u32| {
                let i = (y * size + x) as usize;
                let (f0, d0) = (gbuffer.face[i], gbuffer.depth[i]);
                let (x0, x1, y0, y1) = (
                    x.saturating_sub(1),
                    (x + 1).min(size - 1),
                    y.saturating_sub(1),
                    (y + 1).min(size - 1),
                );
                (y0..=y1).any(|yy| {
                    (x0..=x1).any(|xx| {
                        let j = (yy * size + xx) as usize;
                        (gbuffer.face[j] == NO_FACE) != (f0 == NO_FACE)
                            || (f0 != NO_FACE && (gbuffer.depth[j] - d0).abs() > depth_jump)
                    })
                })
            };
            let grid = (spp as f32).sqrt() as u32;
            let stratified = grid * grid == spp;
            for y in 0..size {
                for x in 0..size {
                    if !edge(x, y) {
                        continue;
                    }
                    for s in 1..spp {
                        let seed = ((y * size + x) * spp + s).wrapping_mul(2);
                        let (u, v) = (hash01(seed), hash01(seed + 1));
                        let (jx, jy) = if stratified {
                            (
                                ((s % grid) as f32 + u) / grid as f32,
                                ((s / grid) as f32 + v) / grid as f32,
                            )
                        } else {
                            (u, v)
                        };
                        let d = self.ray_dir(x as f32 + jx, y as f32 + jy);
                        scratch.rays.push(Ray::new(origin, apply(&inv, d)));
                        scratch.sample_pixel.push(y * size + x);
                    }
                }
            }
            let extra = scratch.rays.len() - npix;
            if extra > 0 {
                scratch.hits.resize(npix + extra, None);
                let (_, tail) = scratch.hits.split_at_mut(npix);
                let t = std::time::Instant::now();
                self.tracer.intersect(&scratch.rays[npix..], tail);
                scratch.trace_secs += t.elapsed().as_secs_f64();
            }
        }

        // 3. Shadow rays towards lit-side lights, compacted and grouped by light (coherent streams).
        scratch.shade.clear();
        scratch.shadow.clear();
        let eps = 1e-4 * self.settings.distance;
        for (l, &light) in lights_mesh.iter().enumerate() {
            for (i, (r, h)) in scratch.rays.iter().zip(&scratch.hits).enumerate() {
                let Some(h) = h else { continue };
                let p = [0, 1, 2].map(|a| r.origin[a] + h.t * r.dir[a]);
                let n = self.facing_normal(h, r.dir);
                let d = sub(light, p);
                let r2 = dot(d, d);
                let cos = dot(n, d) / r2.sqrt();
                if cos > 0.0 {
                    scratch
                        .shade
                        .push((i as u32, l as u8, LIGHT_INTENSITY * cos / r2 * albedo));
                    if self.settings.shadows {
                        let o = [0, 1, 2].map(|a| p[a] + eps * n[a]);
                        scratch.shadow.push(Ray {
                            origin: o,
                            dir: sub(light, o),
                            tnear: 0.0,
                            tfar: 1.0 - 1e-4,
                        });
                    }
                }
            }
        }
        scratch.occluded.clear();
        scratch.occluded.resize(scratch.shadow.len(), false);
        if self.settings.shadows {
            let t = std::time::Instant::now();
            self.tracer.occluded(&scratch.shadow, &mut scratch.occluded);
            scratch.trace_secs += t.elapsed().as_secs_f64();
        }

        // 4. Accumulate: per-sample radiance, averaged per pixel over its samples.
        scratch.radiance.clear();
        scratch.radiance.resize(npix, [0.0; 3]);
        scratch.count.clear();
        scratch.count.resize(npix, 0);
        for &p in &scratch.sample_pixel {
            scratch.count[p as usize] += 1;
        }
        for (k, &(i, l, e)) in scratch.shade.iter().enumerate() {
            if self.settings.shadows && scratch.occluded[k] {
                continue;
            }
            let px = scratch.sample_pixel[i as usize] as usize;
            for c in 0..3 {
                scratch.radiance[px][c] += e * colors[l as usize][c];
            }
        }
        for (r, &n) in scratch.radiance.iter_mut().zip(&scratch.count) {
            *r = r.map(|a| a / n.max(1) as f32);
        }
        let max = scratch
            .radiance
            .iter()
            .flat_map(|c| c.iter().copied())
            .fold(0.0f32, f32::max);
        let scale = if max > 0.0 { 1.0 / max } else { 0.0 };
        let rgb = scratch
            .radiance
            .iter()
            .map(|c| c.map(|v| ((v * scale).powf(1.0 / 2.2) * 255.0 + 0.5).clamp(0.0, 255.0) as u8))
            .collect();
        RenderedView {
            view: *view,
            rgb,
            gbuffer,
        }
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

impl Scratch {
    /// Rays (camera + shadow) the last [`Renderer::render_with`] call cast.
    pub fn rays_cast(&self) -> usize {
        self.rays.len() + self.shadow.len()
    }

    /// Seconds the last [`Renderer::render_with`] call spent inside the tracer.
    pub fn trace_secs(&self) -> f64 {
        self.trace_secs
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
    /// Pixel of each sample (ray).
    sample_pixel: Vec<u32>,
    /// (sample, light, unshadowed irradiance × albedo) for every lit-side light of every hit sample.
    shade: Vec<(u32, u8, f32)>,
    count: Vec<u32>,
    trace_secs: f64,
}
