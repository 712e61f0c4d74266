//! The heat method for geodesic distance (Crane, Weischedel, Wardetzky 2013), prefactored for many sources.

use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::Llt;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Mat, Side};

use super::laplacian::{cot_at, cotan_laplacian_triplets, lumped_mass};
use super::GeodesicError;
use crate::{cross, dot, norm, scale3, sub, Mesh, SurfacePoint};

/// Heat-method distances with both linear systems factored once.
pub struct HeatSolver {
    mesh: Mesh,
    /// Cholesky of `M + t·L`.
    heat: Llt<usize, f64>,
    /// Cholesky of `L` with vertex 0 pinned (rows/columns 1..n).
    poisson: Llt<usize, f64>,
    /// Per face: (unit normal, 2·area, cotangents at the three corners).
    faces: Vec<([f64; 3], f64, [f64; 3])>,
    /// The time step used.
    pub t: f64,
}

impl HeatSolver {
    /// Factor the systems for `mesh` with time step `t = factor · h²`, `h` the mean edge length
    /// (`factor = 1` is the paper's default).
    pub fn new(mesh: &Mesh, factor: f64) -> Result<Self, GeodesicError> {
        if mesh.faces.is_empty() {
            return Err(GeodesicError::Empty);
        }
        let n = mesh.vertices.len();
        let h = mesh.mean_edge_length();
        let t = factor * h * h;
        let lt = cotan_laplacian_triplets(mesh);
        let mass = lumped_mass(mesh);
        let mut heat_t: Vec<Triplet<usize, usize, f64>> = lt
            .iter()
            .map(|e| Triplet::new(e.row, e.col, t * e.val))
            .collect();
        // Unreferenced vertices have no mass and no Laplacian row: give them an identity row.
        heat_t.extend(
            mass.iter()
                .enumerate()
                .map(|(i, &m)| Triplet::new(i, i, if m > 0.0 { m } else { 1.0 })),
        );
        let fact =
            |e: faer::sparse::linalg::LltError| GeodesicError::Factorization(format!("{e:?}"));
        let heat_m = SparseColMat::try_new_from_triplets(n, n, &heat_t)
            .map_err(|e| GeodesicError::Factorization(format!("{e:?}")))?;
        let heat = heat_m.sp_cholesky(Side::Lower).map_err(fact)?;
        let mut pois_t: Vec<Triplet<usize, usize, f64>> = lt
            .iter()
            .filter(|e| e.row > 0 && e.col > 0)
            .map(|e| Triplet::new(e.row - 1, e.col - 1, e.val))
            .collect();
        pois_t.extend(
            mass.iter()
                .enumerate()
                .skip(1)
                .filter(|(_, &m)| m == 0.0)
                .map(|(i, _)| Triplet::new(i - 1, i - 1, 1.0)),
        );
        let pois_m = SparseColMat::try_new_from_triplets(n - 1, n - 1, &pois_t)
            .map_err(|e| GeodesicError::Factorization(format!("{e:?}")))?;
        let poisson = pois_m.sp_cholesky(Side::Lower).map_err(fact)?;
        let faces = (0..mesh.faces.len())
            .map(|f| {
                let p = mesh.corners(f);
                let nrm = mesh.face_normal_scaled(f);
                let a2 = norm(nrm);
                let unit = if a2 > 0.0 {
                    scale3(nrm, 1.0 / a2)
                } else {
                    [0.0; 3]
                };
                let cots = [
                    cot_at(p[0], p[1], p[2]),
                    cot_at(p[1], p[2], p[0]),
                    cot_at(p[2], p[0], p[1]),
                ];
                (unit, a2, cots)
            })
            .collect();
        Ok(HeatSolver {
            mesh: mesh.clone(),
            heat,
            poisson,
            faces,
            t,
        })
    }

    /// Distance from a set of source points to every vertex.
    pub fn distance(&self, sources: &[SurfacePoint]) -> Result<Vec<f64>, GeodesicError> {
        let n = self.mesh.vertices.len();
        // 1. Heat flow from the sources.
        let mut rhs = Mat::<f64>::zeros(n, 1);
        for s in sources {
            let w = match *s {
                SurfacePoint::Vertex(v) if (v as usize) < n => s.weights(&self.mesh),
                SurfacePoint::Edge { a, b, .. } if (a as usize) < n && (b as usize) < n => {
                    s.weights(&self.mesh)
                }
                SurfacePoint::Face { f, .. } if (f as usize) < self.mesh.faces.len() => {
                    s.weights(&self.mesh)
                }
                _ => return Err(GeodesicError::BadSource(*s)),
            };
            for (v, wt) in w {
                rhs[(v as usize, 0)] += wt;
            }
        }
        let u = self.heat.solve(&rhs);
        // 2. Normalised negative gradient per face, 3. its integrated divergence per vertex.
        let mut div = vec![0.0; n];
        for (f, face) in self.mesh.faces.iter().enumerate() {
            let (nrm, a2, cots) = self.faces[f];
            if a2 <= 0.0 {
                continue;
            }
            let p = self.mesh.corners(f);
            let mut g = [0.0; 3];
            for k in 0..3 {
                let e = sub(p[(k + 2) % 3], p[(k + 1) % 3]); // edge opposite corner k, counter-clockwise
                let c = cross(nrm, e);
                let uk = u[(face[k] as usize, 0)];
                g = [g[0] + uk * c[0], g[1] + uk * c[1], g[2] + uk * c[2]];
            }
            let gl = norm(g);
            if gl <= 0.0 {
                continue;
            }
            let x = scale3(g, -1.0 / gl);
            for k in 0..3 {
                let (i, j, l) = (k, (k + 1) % 3, (k + 2) % 3);
                let e1 = sub(p[j], p[i]);
                let e2 = sub(p[l], p[i]);
                div[face[i] as usize] += 0.5 * (cots[l] * dot(e1, x) + cots[j] * dot(e2, x));
            }
        }
        // 4. Poisson: L φ = −div (L positive semi-definite), vertex 0 pinned at 0.
        let mut b = Mat::<f64>::zeros(n - 1, 1);
        for i in 1..n {
            b[(i - 1, 0)] = -div[i];
        }
        let x = self.poisson.solve(&b);
        let mut phi = vec![0.0; n];
        for i in 1..n {
            phi[i] = x[(i - 1, 0)];
        }
        // Shift so the distance at the (closest) source is zero.
        let at = |s: &SurfacePoint| {
            s.weights(&self.mesh)
                .iter()
                .map(|&(v, w)| w * phi[v as usize])
                .sum::<f64>()
        };
        let shift = sources.iter().map(at).fold(f64::INFINITY, f64::min);
        for p in &mut phi {
            *p -= shift;
        }
        Ok(phi)
    }
}
