//! The unknowns of a layout solve (fixed, free, or a seam copy bound by its quarter turn) and the
//! quadratic solve over them that both Tutte starts and every SLIM step use (faer's sparse LU and
//! Cholesky).

use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{Argsort, Pair, SparseColMat, SymbolicSparseColMat};
use faer::{Mat, Side};

use super::types::{SeamPair, Uv, CORNERS};
use crate::param::cut::CutMesh;
use crate::param::ParamError;

/// Unknown index of each free (not fixed) vertex, `usize::MAX` for fixed ones, and the count.
pub(super) fn free_index(fixed: &[Option<Uv>]) -> (Vec<usize>, usize) {
    let mut index = vec![usize::MAX; fixed.len()];
    let mut ni = 0;
    for (v, f) in fixed.iter().enumerate() {
        if f.is_none() {
            index[v] = ni;
            ni += 1;
        }
    }
    (index, ni)
}

/// How one cut-mesh vertex's UV depends on the unknowns of a layout solve.
#[derive(Clone, Copy, Debug)]
pub(super) enum Dof {
    Fixed(Uv),
    /// Its own unknowns 2k, 2k + 1.
    Free(usize),
    /// The clockwise quarter turn about `centre` of vertex unknowns `of` (a seam pair's second copy).
    Turned {
        of: usize,
        centre: Uv,
    },
}

/// The unknowns of a layout: every cut-mesh vertex fixed, free, or bound to a free one.
pub(super) struct Dofs {
    pub(super) dof: Vec<Dof>,
    /// Unknown pairs.
    pub(super) n: usize,
}

impl Dofs {
    /// The boundary fixed (the square's arc-length boundary), the interior free.
    pub(super) fn fixed(fixed: &[Option<Uv>]) -> Self {
        let (index, n) = free_index(fixed);
        Dofs {
            dof: fixed
                .iter()
                .zip(&index)
                .map(|(f, &i)| f.map_or(Dof::Free(i), Dof::Fixed))
                .collect(),
            n,
        }
    }

    /// The orbifold's: cones fixed at their corners, each seam pair's second copy the quarter turn
    /// of its first, everything else free.
    pub(super) fn orbifold(cut: &CutMesh, pairs: &[SeamPair]) -> Self {
        let nv = cut.n_vertices();
        let mut fixed = vec![None; nv];
        for (side, &c) in cut.corners.iter().enumerate() {
            fixed[cut.boundary[c] as usize] = Some(CORNERS[side]);
        }
        let mut bound = vec![None; nv];
        for p in pairs {
            if fixed[p.first as usize].is_none() {
                bound[p.second as usize] = Some((p.first as usize, CORNERS[p.cone as usize]));
            }
        }
        let mut index = vec![usize::MAX; nv];
        let mut n = 0;
        for v in 0..nv {
            if fixed[v].is_none() && bound[v].is_none() {
                index[v] = n;
                n += 1;
            }
        }
        let dof = (0..nv)
            .map(|v| match (fixed[v], bound[v]) {
                (Some(uv), _) => Dof::Fixed(uv),
                (None, Some((first, centre))) => Dof::Turned {
                    of: index[first],
                    centre,
                },
                (None, None) => Dof::Free(index[v]),
            })
            .collect();
        Dofs { dof, n }
    }

    /// Coordinate `m` of vertex `v`: `Ok((unknown, sign, offset))` with value sign·z + offset, or
    /// `Err(value)` when fixed.
    #[inline]
    pub(super) fn coord(&self, v: usize, m: usize) -> Result<(usize, f64, f64), f64> {
        match self.dof[v] {
            Dof::Fixed(uv) => Err(uv[m]),
            Dof::Free(k) => Ok((2 * k + m, 1.0, 0.0)),
            // rotate_cw(z, c) = (c0 + z1 − c1, c1 − z0 + c0).
            Dof::Turned { of, centre: c } => Ok(if m == 0 {
                (2 * of + 1, 1.0, c[0] - c[1])
            } else {
                (2 * of, -1.0, c[1] + c[0])
            }),
        }
    }

    /// Every vertex's UV from the unknowns.
    pub(super) fn expand(&self, z: &Mat<f64>) -> Vec<Uv> {
        (0..self.dof.len())
            .map(|v| {
                let c = |m| match self.coord(v, m) {
                    Ok((g, sign, off)) => sign * z[(g, 0)] + off,
                    Err(x) => x,
                };
                [c(0), c(1)]
            })
            .collect()
    }
}

/// The SLIM system's pattern, value order and symbolic Cholesky, shared by a layout's iterations.
pub(super) type SlimSystem = (
    SymbolicSparseColMat<usize>,
    Argsort<usize>,
    SymbolicLlt<usize>,
);

/// Minimise Σ_faces ½ xᵀ h x − bᵀ x over the layout's unknowns (x: a face's six UV coordinates,
/// each fixed, free or bound through `dofs`) by a sparse Cholesky whose
/// pattern and symbolic factorization are computed once per layout (`system`). Returns the unknowns.
pub(super) fn solve_quadratic(
    cut: &CutMesh,
    dofs: &Dofs,
    per_face: &[([[f64; 6]; 6], [f64; 6])],
    system: &mut Option<SlimSystem>,
) -> Result<Mat<f64>, ParamError> {
    let ni = dofs.n;
    // Lower triangle only (the Cholesky reads that side), in a fixed order, so the sparsity pattern
    // and its symbolic factorization are computed once per layout.
    let mut vals = Vec::with_capacity(cut.faces.len() * 21);
    let mut idx = if system.is_none() {
        Vec::with_capacity(cut.faces.len() * 21)
    } else {
        Vec::new()
    };
    let mut rhs = Mat::<f64>::zeros(2 * ni, 1);
    let mut diag = Vec::with_capacity(cut.faces.len() * 6);
    for (f, (h, b)) in cut.faces.iter().zip(per_face) {
        for x in 0..6 {
            let Ok((gx, sx, _)) = dofs.coord(f[x / 2] as usize, x % 2) else {
                continue;
            };
            rhs[(gx, 0)] += sx * b[x];
            for y in 0..6 {
                match dofs.coord(f[y / 2] as usize, y % 2) {
                    Err(value) => rhs[(gx, 0)] -= sx * h[x][y] * value,
                    Ok((gy, sy, oy)) => {
                        rhs[(gx, 0)] -= sx * h[x][y] * oy;
                        if gx >= gy {
                            if gx == gy {
                                diag.push(vals.len());
                            }
                            vals.push(sx * sy * h[x][y]);
                            if system.is_none() {
                                idx.push(Pair::new(gx, gy));
                            }
                        }
                    }
                }
            }
        }
    }
    let err = |detail: String| ParamError::Solve {
        what: "layout system",
        detail,
    };
    if system.is_none() {
        let (sym, order) = SymbolicSparseColMat::try_new_from_indices(2 * ni, 2 * ni, &idx)
            .map_err(|e| err(format!("{e:?}")))?;
        let llt =
            SymbolicLlt::try_new(sym.as_ref(), Side::Lower).map_err(|e| err(format!("{e:?}")))?;
        *system = Some((sym, order, llt));
    }
    let (sym, order, sllt) = system.as_ref().ok_or_else(|| err("no system".into()))?;
    // The weights of nearly collapsed triangles span many orders of magnitude, and the Cholesky can
    // meet a non-positive pivot by cancellation. For SLIM the solve only gives a step direction (the
    // line search keeps every triangle positive), and an orbifold Tutte start is checked for
    // degenerate triangles after it, so a slightly regularised system serves as well: retry with the
    // diagonal raised by 1e-10, 1e-8, 1e-6 of its mean.
    let mean_diag = diag.iter().map(|&i| vals[i].abs()).sum::<f64>() / diag.len().max(1) as f64;
    let mut last = None;
    let mut applied = 0.0;
    for eps in [0.0, 1e-10, 1e-8, 1e-6] {
        // Raise the diagonal from the previous try's to this one's (in place: no copy of the system).
        for &i in &diag {
            vals[i] += (eps - applied) * mean_diag;
        }
        applied = eps;
        let m = SparseColMat::new_from_argsort(sym.clone(), order, &vals)
            .map_err(|e| err(format!("{e:?}")))?;
        match Llt::try_new_with_symbolic(sllt.clone(), m.as_ref(), Side::Lower) {
            Ok(llt) => {
                if eps > 0.0 {
                    tracing::debug!("layout system regularised by {eps:e} of its mean diagonal");
                }
                return Ok(llt.solve(&rhs));
            }
            Err(e) => last = Some(format!("{e:?}")),
        }
    }
    Err(err(last.unwrap_or_default()))
}
