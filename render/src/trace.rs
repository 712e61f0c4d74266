//! Ray casting against one triangle mesh, on Embree 3 or on obvhs (pure Rust).
//!
//! Plain arrays in (`&[[f32; 3]]` vertices, `&[[u32; 3]]` faces), hits out. Both backends return the same
//! [`Hit`] record: the face index in the caller's face order, the barycentric coordinates of the hit
//! point in that face (`p = b0·v0 + b1·v1 + b2·v2`), and the ray parameter `t`.

use rayon::prelude::*;

use crate::RenderError;

/// A ray `origin + t·dir`, `t ∈ (tnear, tfar)`. `dir` need not be normalised; `t` is in units of `dir`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub origin: [f32; 3],
    pub dir: [f32; 3],
    pub tnear: f32,
    pub tfar: f32,
}

impl Ray {
    pub fn new(origin: [f32; 3], dir: [f32; 3]) -> Self {
        Ray {
            origin,
            dir,
            tnear: 0.0,
            tfar: f32::INFINITY,
        }
    }
}

/// The closest hit of a ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Face index in the input face array.
    pub face: u32,
    /// Barycentric coordinates (sum 1) of the hit point in `face`.
    pub bary: [f32; 3],
    /// Ray parameter of the hit.
    pub t: f32,
}

/// Which ray-tracing engine to use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Backend {
    /// Intel Embree 3 (Debian `libembree-dev`), ray streams. The default.
    #[default]
    Embree,
    /// obvhs: a compressed-wide BVH in pure Rust.
    Obvhs,
}

impl std::str::FromStr for Backend {
    type Err = RenderError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "embree" => Ok(Backend::Embree),
            "obvhs" => Ok(Backend::Obvhs),
            other => Err(RenderError::UnknownBackend(other.to_string())),
        }
    }
}

/// A committed acceleration structure over one mesh.
pub trait Tracer: Send + Sync {
    /// Closest hit of every ray (`out[i]` for `rays[i]`), in parallel over all cores.
    fn intersect(&self, rays: &[Ray], out: &mut [Option<Hit>]);
    /// Whether each ray hits anything in `(tnear, tfar)` (shadow rays).
    fn occluded(&self, rays: &[Ray], out: &mut [bool]);
    /// The backend behind this tracer.
    fn backend(&self) -> Backend;
}

/// Build a tracer over `vertices` / `faces` with the chosen backend.
pub fn build_tracer(
    backend: Backend,
    vertices: &[[f32; 3]],
    faces: &[[u32; 3]],
) -> Result<Box<dyn Tracer>, RenderError> {
    if faces.is_empty() {
        return Err(RenderError::EmptyMesh);
    }
    let n = vertices.len();
    if let Some((fi, f)) = faces
        .iter()
        .enumerate()
        .find(|(_, f)| f.iter().any(|&v| v as usize >= n))
    {
        return Err(RenderError::IndexOutOfRange {
            face: fi,
            index: f.iter().copied().max().unwrap_or(0),
            vertices: n,
        });
    }
    Ok(match backend {
        Backend::Embree => Box::new(embree_backend::EmbreeTracer::new(vertices, faces)?),
        Backend::Obvhs => Box::new(obvhs_backend::ObvhsTracer::new(vertices, faces)),
    })
}

/// Rays per parallel work item: big enough for Embree's stream path, small enough to balance cores.
const CHUNK: usize = 1024;

mod embree_backend {
    use super::*;
    use embree::sys;
    use std::ptr;

    /// Owns an Embree device and a committed scene with one triangle geometry (geometry id 0).
    pub struct EmbreeTracer {
        device: sys::RTCDevice,
        scene: sys::RTCScene,
    }

    // SAFETY: a committed Embree scene is safe to query concurrently from many threads (Embree's API
    // contract for rtcIntersect*/rtcOccluded*); nothing mutates it after `new`.
    unsafe impl Send for EmbreeTracer {}
    unsafe impl Sync for EmbreeTracer {}

    impl EmbreeTracer {
        pub fn new(vertices: &[[f32; 3]], faces: &[[u32; 3]]) -> Result<Self, RenderError> {
            // SAFETY: plain Embree C API use; buffers are sized by Embree and filled within bounds.
            unsafe {
                let device = sys::rtcNewDevice(ptr::null());
                if device.is_null() {
                    return Err(RenderError::Embree("rtcNewDevice returned null".into()));
                }
                let scene = sys::rtcNewScene(device);
                let geom = sys::rtcNewGeometry(device, sys::RTCGeometryType::TRIANGLE);
                // Vertex buffer: Embree reads 16 bytes at the last vertex, so pad with one extra item.
                let vb = sys::rtcSetNewGeometryBuffer(
                    geom,
                    sys::RTCBufferType::VERTEX,
                    0,
                    sys::RTCFormat::FLOAT3,
                    12,
                    vertices.len() + 1,
                ) as *mut [f32; 3];
                let ib = sys::rtcSetNewGeometryBuffer(
                    geom,
                    sys::RTCBufferType::INDEX,
                    0,
                    sys::RTCFormat::UINT3,
                    12,
                    faces.len(),
                ) as *mut [u32; 3];
                if vb.is_null() || ib.is_null() {
                    sys::rtcReleaseGeometry(geom);
                    sys::rtcReleaseScene(scene);
                    sys::rtcReleaseDevice(device);
                    return Err(RenderError::Embree(
                        "could not allocate geometry buffers".into(),
                    ));
                }
                ptr::copy_nonoverlapping(vertices.as_ptr(), vb, vertices.len());
                *vb.add(vertices.len()) = [0.0; 3];
                ptr::copy_nonoverlapping(faces.as_ptr(), ib, faces.len());
                sys::rtcCommitGeometry(geom);
                sys::rtcAttachGeometry(scene, geom);
                sys::rtcReleaseGeometry(geom);
                sys::rtcCommitScene(scene);
                let err = sys::rtcGetDeviceError(device);
                if err != sys::RTCError::NONE {
                    sys::rtcReleaseScene(scene);
                    sys::rtcReleaseDevice(device);
                    return Err(RenderError::Embree(format!(
                        "scene commit failed: error {:?}",
                        err
                    )));
                }
                Ok(EmbreeTracer { device, scene })
            }
        }
    }

    impl Drop for EmbreeTracer {
        fn drop(&mut self) {
            // SAFETY: handles were created in `new` and are released exactly once.
            unsafe {
                sys::rtcReleaseScene(self.scene);
                sys::rtcReleaseDevice(self.device);
            }
        }
    }

    fn context() -> sys::RTCIntersectContext {
        sys::RTCIntersectContext {
            flags: sys::RTCIntersectContextFlags::COHERENT,
            filter: None,
            instID: [u32::MAX; 1],
        }
    }

    fn to_embree(r: &Ray) -> sys::RTCRay {
        sys::RTCRay {
            org_x: r.origin[0],
            org_y: r.origin[1],
            org_z: r.origin[2],
            tnear: r.tnear,
            dir_x: r.dir[0],
            dir_y: r.dir[1],
            dir_z: r.dir[2],
            time: 0.0,
            tfar: r.tfar,
            mask: u32::MAX,
            id: 0,
            flags: 0,
        }
    }

    const INVALID: u32 = u32::MAX;

    impl Tracer for EmbreeTracer {
        fn intersect(&self, rays: &[Ray], out: &mut [Option<Hit>]) {
            assert_eq!(rays.len(), out.len(), "one output slot per ray");
            rays.par_chunks(CHUNK)
                .zip(out.par_chunks_mut(CHUNK))
                .for_each_init(
                    || Vec::with_capacity(CHUNK),
                    |buf: &mut Vec<sys::RTCRayHit>, (rs, os)| {
                        buf.clear();
                        buf.extend(rs.iter().map(|r| sys::RTCRayHit {
                            ray: to_embree(r),
                            hit: sys::RTCHit {
                                Ng_x: 0.0,
                                Ng_y: 0.0,
                                Ng_z: 0.0,
                                u: 0.0,
                                v: 0.0,
                                primID: INVALID,
                                geomID: INVALID,
                                instID: [INVALID; 1],
                            },
                        }));
                        let mut ctx = context();
                        // SAFETY: `buf` holds `rs.len()` contiguous RTCRayHit records of the stated stride.
                        unsafe {
                            sys::rtcIntersect1M(
                                self.scene,
                                &mut ctx,
                                buf.as_mut_ptr(),
                                buf.len() as u32,
                                std::mem::size_of::<sys::RTCRayHit>(),
                            );
                        }
                        for (o, rh) in os.iter_mut().zip(buf.iter()) {
                            *o = (rh.hit.geomID != INVALID).then_some(Hit {
                                face: rh.hit.primID,
                                bary: [1.0 - rh.hit.u - rh.hit.v, rh.hit.u, rh.hit.v],
                                t: rh.ray.tfar,
                            });
                        }
                    },
                );
        }

        fn occluded(&self, rays: &[Ray], out: &mut [bool]) {
            assert_eq!(rays.len(), out.len(), "one output slot per ray");
            rays.par_chunks(CHUNK)
                .zip(out.par_chunks_mut(CHUNK))
                .for_each_init(
                    || Vec::with_capacity(CHUNK),
                    |buf: &mut Vec<sys::RTCRay>, (rs, os)| {
                        buf.clear();
                        buf.extend(rs.iter().map(to_embree));
                        let mut ctx = context();
                        // SAFETY: as in `intersect`.
                        unsafe {
                            sys::rtcOccluded1M(
                                self.scene,
                                &mut ctx,
                                buf.as_mut_ptr(),
                                buf.len() as u32,
                                std::mem::size_of::<sys::RTCRay>(),
                            );
                        }
                        // Embree marks an occluded ray by setting tfar to -inf.
                        for (o, r) in os.iter_mut().zip(buf.iter()) {
                            *o = r.tfar == f32::NEG_INFINITY;
                        }
                    },
                );
        }

        fn backend(&self) -> Backend {
            Backend::Embree
        }
    }
}

mod obvhs_backend {
    use super::*;
    use glam::Vec3A;
    use obvhs::cwbvh::{builder::build_cwbvh_from_tris, CwBvh};
    use obvhs::ray::{Ray as ORay, RayHit as OHit};
    use obvhs::triangle::Triangle;
    use obvhs::BvhBuildParams;
    use std::time::Duration;

    pub struct ObvhsTracer {
        bvh: CwBvh,
        tris: Vec<Triangle>,
    }

    impl ObvhsTracer {
        pub fn new(vertices: &[[f32; 3]], faces: &[[u32; 3]]) -> Self {
            let tris: Vec<Triangle> = faces
                .iter()
                .map(|f| Triangle {
                    v0: Vec3A::from(vertices[f[0] as usize]),
                    v1: Vec3A::from(vertices[f[1] as usize]),
                    v2: Vec3A::from(vertices[f[2] as usize]),
                })
                .collect();
            let mut t = Duration::default();
            let bvh = build_cwbvh_from_tris(&tris, BvhBuildParams::medium_build(), &mut t);
            ObvhsTracer { bvh, tris }
        }

        fn closest(&self, r: &Ray) -> Option<Hit> {
            let ray = ORay::new(Vec3A::from(r.origin), Vec3A::from(r.dir), r.tnear, r.tfar);
            let mut hit = OHit::none();
            let tris = &self.tris;
            let prims = &self.bvh.primitive_indices;
            if !self.bvh.ray_traverse(ray, &mut hit, |ray, id| {
                tris[prims[id] as usize].intersect(ray)
            }) {
                return None;
            }
            let face = prims[hit.primitive_id as usize];
            let tri = &tris[face as usize];
            let p = ray.origin + ray.direction * hit.t;
            Some(Hit {
                face,
                bary: barycentric(tri, p),
                t: hit.t,
            })
        }
    }

    /// Barycentric coordinates of `p` (on the triangle's plane): `p = v0 + b1·e1 + b2·e2`.
    fn barycentric(tri: &Triangle, p: Vec3A) -> [f32; 3] {
        let (e1, e2, d) = (tri.v1 - tri.v0, tri.v2 - tri.v0, p - tri.v0);
        let n = e1.cross(e2);
        let nn = n.length_squared().max(f32::MIN_POSITIVE);
        let b1 = d.cross(e2).dot(n) / nn;
        let b2 = e1.cross(d).dot(n) / nn;
        [1.0 - b1 - b2, b1, b2]
    }

    impl Tracer for ObvhsTracer {
        fn intersect(&self, rays: &[Ray], out: &mut [Option<Hit>]) {
            assert_eq!(rays.len(), out.len(), "one output slot per ray");
            rays.par_chunks(CHUNK)
                .zip(out.par_chunks_mut(CHUNK))
                .for_each(|(rs, os)| {
                    for (o, r) in os.iter_mut().zip(rs) {
                        *o = self.closest(r);
                    }
                });
        }

        fn occluded(&self, rays: &[Ray], out: &mut [bool]) {
            assert_eq!(rays.len(), out.len(), "one output slot per ray");
            rays.par_chunks(CHUNK)
                .zip(out.par_chunks_mut(CHUNK))
                .for_each(|(rs, os)| {
                    for (o, r) in os.iter_mut().zip(rs) {
                        *o = self.closest(r).is_some();
                    }
                });
        }

        fn backend(&self) -> Backend {
            Backend::Obvhs
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn triangle() -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
        (
            vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            vec![[0, 1, 2]],
        )
    }

    fn check_backend(b: Backend) {
        let (v, f) = triangle();
        let tracer = build_tracer(b, &v, &f).expect("tracer");
        assert_eq!(tracer.backend(), b);
        let rays = [
            Ray::new([0.2, 0.3, 5.0], [0.0, 0.0, -1.0]),
            Ray::new([0.8, 0.8, 5.0], [0.0, 0.0, -1.0]), // outside the triangle
            Ray::new([0.2, 0.3, -5.0], [0.0, 0.0, 2.0]), // from behind, unnormalised dir
        ];
        let mut hits = [None; 3];
        tracer.intersect(&rays, &mut hits);
        let h = hits[0].expect("ray 0 hits");
        assert_eq!(h.face, 0);
        assert!((h.t - 5.0).abs() < 1e-5, "t = {}", h.t);
        let want = [0.5, 0.2, 0.3];
        for k in 0..3 {
            assert!(
                (h.bary[k] - want[k]).abs() < 1e-5,
                "{b:?} bary {:?}",
                h.bary
            );
        }
        assert!(hits[1].is_none());
        let h2 = hits[2].expect("ray 2 hits from behind");
        assert!((h2.t - 2.5).abs() < 1e-5);
        let mut occ = [false; 3];
        tracer.occluded(&rays, &mut occ);
        assert_eq!(occ, [true, false, true]);
        // A shadow ray stopping before the triangle is not occluded.
        let short = [Ray {
            tfar: 4.0,
            ..rays[0]
        }];
        let mut occ1 = [true];
        tracer.occluded(&short, &mut occ1);
        assert!(!occ1[0]);
    }

    #[test]
    fn embree_ray_hits_triangle() {
        check_backend(Backend::Embree);
    }

    #[test]
    fn obvhs_ray_hits_triangle() {
        check_backend(Backend::Obvhs);
    }

    #[test]
    fn rejects_bad_index() {
        let (v, _) = triangle();
        let err = build_tracer(Backend::Embree, &v, &[[0, 1, 3]])
            .err()
            .expect("error");
        assert!(err.to_string().contains("index 3"), "{err}");
    }
}
