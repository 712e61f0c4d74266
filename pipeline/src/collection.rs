//! Cycle-consistent maps of a collection (`semmap collection M1 M2 ... --landmarks DIR --out DIR`,
//! thesis §3.2.5.5): the first member's square is the hub; one map h_i from the hub to each other
//! member's square is distilled, all together (`semmap_models::distil::distil_collection`: the
//! landmarks as keypoints, the fold and seam terms, and the symmetric Dirichlet energy of every
//! pair's map). The map between members i and j is the composition f_j ∘ h_j ∘ h_i⁻¹ ∘ f_i⁻¹, so
//! Ψ_{j→k} ∘ Ψ_{i→j} = Ψ_{i→k} by construction; [`CollectionReport::cycle_error_max`] measures how
//! closely the written tables keep it (h_i⁻¹ by Newton).
//!
//! Landmarks: `DIR/<member file stem>.txt` for every member, one landmark a line — a 0-based vertex
//! index of the file, or `face b0 b1 b2` — line k of every file the same landmark (`#` comments
//! and blank lines skipped). Three spread ones are every member's cones.
//!
//! Writes `OUT/<stem i>_to_<stem j>.txt` for every ordered pair (FORMATS.md tables, in the files'
//! vertex and face indices) and `OUT/collection.json`.

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use rstar::primitives::GeomWithData;
use rstar::RTree;
use semmap_models::distil::{distil_collection, CollectionReport as Training, DistilSettings};
use semmap_models::surface::Surface;

use crate::landmarks::LandmarkError;
use crate::map::{locator, SideA, SideB};
use crate::mesh::{
    io::write_atomic, Correspondence, FacePoint, Mesh, MeshError, RepairSettings, Repaired,
    Topology,
};
use crate::param::{Cones, LayoutSettings, ParamError, SquareParam};

#[derive(Debug, thiserror::Error)]
pub enum CollectionError {
    #[error(transparent)]
    Mesh(#[from] MeshError),
    #[error(transparent)]
    Landmarks(#[from] LandmarkError),
    #[error("{0}")]
    Usage(String),
    #[error("{path}: cut and layout: {source}")]
    Layout { path: PathBuf, source: ParamError },
    #[error("cones from the landmarks: {0}")]
    Cones(ParamError),
    #[error(transparent)]
    Map(#[from] crate::map::MapError),
    #[error(transparent)]
    Model(#[from] semmap_models::ModelError),
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct CollectionSettings {
    pub distil: DistilSettings,
    /// Weight of the all-pairs symmetric Dirichlet energy (0: independent landmark maps from the hub).
    pub w_pairs: f64,
    pub layout: LayoutSettings,
    #[serde(skip)]
    pub repair: Option<RepairSettings>,
}

impl Default for CollectionSettings {
    fn default() -> Self {
        CollectionSettings {
            distil: DistilSettings::default(),
            w_pairs: 1.0,
            layout: LayoutSettings::default(),
            repair: Some(RepairSettings::default()),
        }
    }
}

/// What `collection.json` holds.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CollectionReport {
    pub members: Vec<String>,
    pub landmarks: usize,
    /// The landmarks (line numbers from 0) that are every member's cones: root, a, c.
    pub cone_landmarks: [usize; 3],
    pub training: Training,
    /// Per ordered pair (i, j): the mean distance, ÷ √area(j), between member j's landmarks and the
    /// images of member i's.
    pub landmark_error: Vec<(usize, usize, f64)>,
    /// Per ordered pair: percent of member i's triangles whose image is inverted
    /// ([`crate::metrics::inv`]).
    pub inv_percent: Vec<(usize, usize, f64)>,
    /// Largest distance (÷ √area of the last member) between Ψ_{j→k}(Ψ_{i→j}(x)) composed through
    /// the written tables and Ψ_{i→k}(x), over every vertex x of member i, for the triples tried.
    pub cycle_error_max: f64,
    pub cycle_triples: Vec<[usize; 3]>,
    pub seconds: f64,
}

/// A collection's maps: the tables per ordered pair, on the repaired surfaces.
pub struct Collection {
    pub paths: Vec<PathBuf>,
    pub members: Vec<Repaired>,
    /// `tables[i][j]`: member i's vertices on member j (empty for i = j).
    pub tables: Vec<Vec<Vec<FacePoint>>>,
    pub report: CollectionReport,
}

fn stem(p: &Path) -> String {
    p.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "member".into())
}

/// One landmark file: a surface point of `m` (the file's mesh) a line.
fn read_points(path: &Path, m: &Mesh) -> Result<Vec<FacePoint>, LandmarkError> {
    let text = std::fs::read_to_string(path).map_err(|source| LandmarkError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    crate::landmarks::parse_points(path, &text, m)
}

/// The vertex nearest to a face point.
fn corner(m: &Mesh, p: &FacePoint) -> u32 {
    m.faces[p.face as usize][p.nearest_corner()]
}

/// Three landmarks that can be every member's cones: the landmark cone options of the first two
/// members (most spread first), the first whose vertices are distinct and apart on every member.
fn pick_cone_landmarks(
    members: &[Repaired],
    lm: &[Vec<FacePoint>],
) -> Result<[usize; 3], CollectionError> {
    let (a, b) = (&members[0].mesh, &members[1].mesh);
    let pairs: Vec<Correspondence> = lm[0]
        .iter()
        .zip(&lm[1])
        .map(|(&pa, &pb)| Correspondence {
            a: pa,
            b: pb,
            view: 0,
            similarity: 1.0,
        })
        .collect();
    let options =
        crate::param::landmark_cone_options(a, b, &pairs, 20).map_err(CollectionError::Cones)?;
    let topos: Vec<Topology> = members.iter().map(|r| Topology::new(&r.mesh)).collect();
    for o in &options {
        // Back from the hub's cone vertices to landmark indices.
        let index = |v: u32| lm[0].iter().position(|p| corner(a, p) == v);
        let (Some(r), Some(x), Some(c)) = (index(o.a.root), index(o.a.a), index(o.a.c)) else {
            continue;
        };
        let ok = members.iter().zip(&topos).enumerate().all(|(i, (m, t))| {
            let v = [r, x, c].map(|k| corner(&m.mesh, &lm[i][k]));
            v[0] != v[1]
                && v[0] != v[2]
                && v[1] != v[2]
                && [(0, 1), (0, 2), (1, 2)]
                    .iter()
                    .all(|&(p, q)| !t.vertex_neighbors(v[p] as usize).any(|n| n == v[q]))
        });
        if ok {
            return Ok([r, x, c]);
        }
    }
    Err(CollectionError::Usage(
        "no three landmarks are apart on every member (cones need three distinct, non-adjacent vertices on each shape): give more spread landmarks".into(),
    ))
}

/// UV of every vertex of `m` on its layout (first copy).
fn vertex_uvs(m: &Mesh, p: &SquareParam) -> Vec<[f32; 2]> {
    (0..m.vertices.len())
        .map(|v| {
            let c = p.cut.from_input[v];
            let u = if c != crate::mesh::topology::NONE {
                p.vertex_uv(c)
            } else {
                [0.0, 0.0]
            };
            [u[0] as f32, u[1] as f32]
        })
        .collect()
}

/// Map every member onto every other through the hub.
pub fn run(
    paths: &[PathBuf],
    landmarks: &Path,
    s: &CollectionSettings,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<Collection, CollectionError> {
    let t0 = std::time::Instant::now();
    if paths.len() < 2 {
        return Err(CollectionError::Usage(
            "a collection needs at least two meshes".into(),
        ));
    }
    let mut stems: Vec<String> = paths.iter().map(|p| stem(p)).collect();
    stems.sort();
    if stems.windows(2).any(|w| w[0] == w[1]) {
        return Err(CollectionError::Usage(
            "two members share a file name; their landmark files and tables would collide".into(),
        ));
    }
    // Every input is read and checked before any work.
    let members: Vec<Repaired> = paths
        .iter()
        .map(|p| crate::pair::load_surface(p, s.repair.as_ref()))
        .collect::<Result<_, _>>()?;
    let mut lm = Vec::with_capacity(paths.len());
    for (p, r) in paths.iter().zip(&members) {
        let f = landmarks.join(format!("{}.txt", stem(p)));
        let on_file = read_points(&f, &r.file)?;
        lm.push(
            on_file
                .into_iter()
                .map(|q| r.from_file(q))
                .collect::<Vec<_>>(),
        );
    }
    let n = lm[0].len();
    if let Some(i) = lm.iter().position(|l| l.len() != n) {
        return Err(CollectionError::Usage(format!(
            "{} has {} landmarks, {} has {n}: every member needs the same landmarks, line by line",
            landmarks.join(format!("{}.txt", stem(&paths[i]))).display(),
            lm[i].len(),
            landmarks.join(format!("{}.txt", stem(&paths[0]))).display()
        )));
    }
    if n < 3 {
        return Err(CollectionError::Usage(format!(
            "{n} landmarks: three or more are needed (three of them are the cones)"
        )));
    }
    let cone_lm = pick_cone_landmarks(&members, &lm)?;
    let params: Vec<SquareParam> = members
        .par_iter()
        .zip(&lm)
        .zip(paths)
        .map(|((r, l), path)| {
            let [root, a, c] = cone_lm.map(|k| corner(&r.mesh, &l[k]));
            SquareParam::new(
                &r.mesh,
                &Topology::new(&r.mesh),
                Cones { root, a, c },
                &s.layout,
            )
            .map_err(|source| CollectionError::Layout {
                path: path.clone(),
                source,
            })
        })
        .collect::<Result<_, _>>()?;
    // The hub is member 0; the other members are problems from it.
    let hub = &members[0].mesh;
    let side_a = SideA::new(hub, &params[0])?;
    let sides: Vec<SideB> = members[1..]
        .iter()
        .zip(&params[1..])
        .map(|(r, p)| SideB::new(&r.mesh, p))
        .collect::<Result<_, _>>()?;
    let locators: Vec<_> = params[1..].iter().map(locator).collect();
    let hub_uv: Vec<[f32; 2]> = lm[0]
        .iter()
        .map(|q| {
            let u = params[0].uv_in_face(q.face, q.bary);
            [u[0] as f32, u[1] as f32]
        })
        .collect();
    let problems: Vec<_> = sides
        .iter()
        .zip(&locators)
        .zip(&lm[1..])
        .map(|((side, loc), l)| {
            let q: Vec<[f32; 3]> = l
                .iter()
                .map(|p| p.position(&side.normalized).map(|x| x as f32))
                .collect();
            side_a.problem(
                &side.surface as &dyn Surface,
                loc,
                (hub.area() / side.normalized.area()).sqrt(),
                (Vec::new(), Vec::new()),
                (hub_uv.clone(), q),
            )
        })
        .collect();
    let scales: Vec<f64> = problems.iter().map(|p| p.jacobian_scale).collect();
    let (maps, training) = distil_collection(
        &side_a.surface,
        &problems,
        &scales,
        &s.distil,
        s.w_pairs,
        progress,
    )?;

    // Every member's vertices on the hub: its own UVs for the hub, h_i⁻¹ for the others (Newton
    // from the hub vertex whose image is nearest).
    let k = members.len();
    let hub_vertex_uv = vertex_uvs(hub, &params[0]);
    let mut on_hub: Vec<Vec<[f32; 2]>> = vec![hub_vertex_uv.clone()];
    for (i, h) in maps.iter().enumerate() {
        let img = h.map(&hub_vertex_uv)?;
        let tree = RTree::bulk_load(
            img.iter()
                .enumerate()
                .map(|(v, u)| GeomWithData::new([u[0] as f64, u[1] as f64], v))
                .collect(),
        );
        let targets = vertex_uvs(&members[i + 1].mesh, &params[i + 1]);
        let start: Vec<[f32; 2]> = targets
            .iter()
            .map(|u| {
                tree.nearest_neighbor([u[0] as f64, u[1] as f64])
                    .map_or([0.0, 0.0], |n| hub_vertex_uv[n.data])
            })
            .collect();
        let (pre, res) = h.invert(&targets, &start, 12)?;
        on_hub.push(
            pre.into_iter()
                .zip(res)
                .zip(start)
                .map(|((u, r), s)| if r > 1e-4 { s } else { u })
                .collect(),
        );
    }
    // From the hub to member j.
    let to_member = |j: usize, u: &[[f32; 2]]| -> Result<Vec<[f32; 2]>, CollectionError> {
        Ok(if j == 0 {
            u.to_vec()
        } else {
            maps[j - 1].map(u)?
        })
    };
    let locate = |j: usize, u: &[f32; 2]| -> FacePoint {
        let q = [
            (u[0] as f64).clamp(-1.0, 1.0),
            (u[1] as f64).clamp(-1.0, 1.0),
        ];
        match params[j].locate_cover(q) {
            Some((t, bary)) => FacePoint::new(params[j].cover.face[t as usize], bary),
            None => FacePoint::new(0, [1.0 / 3.0; 3]),
        }
    };
    let mut tables = vec![vec![Vec::new(); k]; k];
    for i in 0..k {
        for j in 0..k {
            if i != j {
                let img = to_member(j, &on_hub[i])?;
                tables[i][j] = img.par_iter().map(|u| locate(j, u)).collect();
            }
        }
    }
    // Cycle consistency through the tables: Ψ_{i→j}'s face points back to UVs on j (exact, the
    // layouts are piecewise linear), to the hub by h_j⁻¹, on to k; against Ψ_{i→k}.
    let triples: Vec<[usize; 3]> = if k >= 3 {
        vec![[0, 1, 2], [1, 2, 0], [k - 1, 0, 1]]
    } else {
        vec![[0, 1, 0], [1, 0, 1]]
    };
    let mut cycle_max: f64 = 0.0;
    for &[i, j, l] in &triples {
        let uv_j: Vec<[f32; 2]> = tables[i][j]
            .iter()
            .map(|p| {
                let u = params[j].uv_in_face(p.face, p.bary);
                [u[0] as f32, u[1] as f32]
            })
            .collect();
        let back = if j == 0 {
            uv_j
        } else {
            let (pre, _) = maps[j - 1].invert(&uv_j, &on_hub[i], 12)?;
            pre
        };
        let via = to_member(l, &back)?;
        // Ψ_{i→i} is x itself, through the hub like the rest.
        let own: Vec<FacePoint>;
        let direct: &[FacePoint] = if i == l {
            own = to_member(l, &on_hub[i])?
                .par_iter()
                .map(|u| locate(l, u))
                .collect();
            &own
        } else {
            &tables[i][l]
        };
        let m = &members[l].mesh;
        let scale = m.area().sqrt();
        for (u, d) in via.iter().zip(direct) {
            let p = locate(l, u).position(m);
            let q = d.position(m);
            cycle_max = cycle_max.max(crate::mesh::dist(p, q) / scale);
        }
    }
    let mut landmark_error = Vec::new();
    let mut inv_percent = Vec::new();
    for i in 0..k {
        // i's landmarks on the hub, like its vertices.
        let u: Vec<[f32; 2]> = lm[i]
            .iter()
            .map(|p| {
                let q = params[i].uv_in_face(p.face, p.bary);
                [q[0] as f32, q[1] as f32]
            })
            .collect();
        let hub_pts = if i == 0 {
            u
        } else {
            let start: Vec<[f32; 2]> = lm[i]
                .iter()
                .map(|p| on_hub[i][corner(&members[i].mesh, p) as usize])
                .collect();
            maps[i - 1].invert(&u, &start, 12)?.0
        };
        for j in 0..k {
            if i == j {
                continue;
            }
            let img = to_member(j, &hub_pts)?;
            let m = &members[j].mesh;
            let err: f64 = img
                .iter()
                .zip(&lm[j])
                .map(|(u, q)| crate::mesh::dist(locate(j, u).position(m), q.position(m)))
                .sum::<f64>()
                / n as f64
                / m.area().sqrt();
            landmark_error.push((i, j, err));
            let (inv, _) = crate::metrics::inv(&members[i].mesh, m, &tables[i][j]);
            inv_percent.push((i, j, inv));
        }
    }
    let report = CollectionReport {
        members: paths.iter().map(|p| p.display().to_string()).collect(),
        landmarks: n,
        cone_landmarks: cone_lm,
        training,
        landmark_error,
        inv_percent,
        cycle_error_max: cycle_max,
        cycle_triples: triples,
        seconds: t0.elapsed().as_secs_f64(),
    };
    Ok(Collection {
        paths: paths.to_vec(),
        members,
        tables,
        report,
    })
}

/// Write every ordered pair's table (in the files' indices) and `collection.json` (last).
pub fn write(c: &Collection, out: &Path) -> Result<(), CollectionError> {
    std::fs::create_dir_all(out).map_err(|source| MeshError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    let k = c.members.len();
    for i in 0..k {
        for j in 0..k {
            if i == j {
                continue;
            }
            let (t, _) = c.members[i].file_table(&c.tables[i][j], &c.members[j]);
            crate::metrics::write_table(
                &out.join(format!(
                    "{}_to_{}.txt",
                    stem(&c.paths[i]),
                    stem(&c.paths[j])
                )),
                &t,
            )?;
        }
    }
    write_atomic(
        &out.join("collection.json"),
        serde_json::to_string_pretty(&c.report)?.as_bytes(),
    )?;
    Ok(())
}
