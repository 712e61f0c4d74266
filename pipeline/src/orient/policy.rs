//! Which up axes the orientation search may choose for each shape, and the defaults of `semmap A B`
//! (files of one source pool their ground-support evidence; files of other formats do not).

use std::path::Path;

use super::estimate::UpEstimate;
use crate::mesh::UpAxis;
use crate::Mesh;

/// A shape's up axis as asked for: one of the six, or estimated from its ground supports
/// ([`super::estimate`]). Written "+y", …, or "auto".
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Up {
    Axis(UpAxis),
    Auto,
}

impl From<UpAxis> for Up {
    fn from(a: UpAxis) -> Self {
        Up::Axis(a)
    }
}

impl std::str::FromStr for Up {
    type Err = crate::mesh::up::BadAxis;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s == "auto" {
            Ok(Up::Auto)
        } else {
            s.parse().map(Up::Axis)
        }
    }
}

impl std::fmt::Display for Up {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Up::Axis(a) => a.fmt(f),
            Up::Auto => f.write_str("auto"),
        }
    }
}

impl serde::Serialize for Up {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// Which up axes the orientation search may choose for each shape.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct UpChoice {
    /// A's up axis, fixed (or [`Up::Auto`]: estimated from the shapes' ground supports,
    /// [`super::estimate`]); `None`: searched.
    pub a: Option<Up>,
    /// B's up axis, fixed or estimated; `None`: searched.
    pub b: Option<Up>,
    /// The shapes are taken to share an up axis, as files from one source do: "auto" pools both
    /// shapes' evidence ([`super::estimate::estimate_shared_up`]) instead of each shape's own, and
    /// where B's up is searched, B's axis equal to A's wins unless another scores
    /// [`SAME_UP_MARGIN`] more.
    pub pooled: bool,
    /// Where an "auto" estimate rests on the extent or the tie order alone (weak), take this axis
    /// instead (the default: "+y", the file as given); `None`: the estimate even so.
    pub weak: Option<UpAxis>,
    /// Where B's "auto" estimate is weak, search B's up instead of taking `weak`.
    #[serde(default)]
    pub search_weak_b: bool,
}

impl UpChoice {
    /// What `semmap A B` does without `--up`: A's up estimated from both shapes pooled where
    /// their ground contacts decide, else A as given (+y); B's searched against A.
    pub fn default_pair() -> UpChoice {
        UpChoice {
            a: Some(Up::Auto),
            b: None,
            pooled: true,
            weak: Some(UpAxis::PosY),
            search_weak_b: false,
        }
    }

    /// The default for two files that do not look like one source (`semmap A B` with files of
    /// different formats, e.g. spot.obj onto a SMAL_r .off): nothing pooled, since one shape's
    /// convention says nothing of the other's. Each shape's up from its own ground supports where
    /// they decide; else A as given (+y) and B searched against A, with no preference for A's axis.
    pub fn default_separate() -> UpChoice {
        UpChoice {
            a: Some(Up::Auto),
            b: Some(Up::Auto),
            pooled: false,
            weak: Some(UpAxis::PosY),
            search_weak_b: true,
        }
    }

    /// The default for a pair of files: [`UpChoice::default_pair`] when they look like one source
    /// (the same format, case aside: files from one source share an up axis, which the pooled
    /// estimate assumes), else [`UpChoice::default_separate`] (spot.obj onto a SMAL_r .off: +y up
    /// against −y up).
    pub fn for_files(a: &Path, b: &Path) -> UpChoice {
        let ext = |p: &Path| {
            p.extension()
                .map(|e| e.to_string_lossy().to_ascii_lowercase())
        };
        if ext(a) == ext(b) {
            UpChoice::default_pair()
        } else {
            UpChoice::default_separate()
        }
    }

    /// [`Up::Auto`] replaced by the estimated up axis (see the fields). The estimates of A and B, and
    /// third the pooled one, are computed whether or not they are used (they take milliseconds
    /// and go into the report).
    pub fn resolve(&self, a: &Mesh, b: &Mesh) -> (UpChoice, Vec<UpEstimate>) {
        let (ea, eb) = (
            super::estimate::estimate_up(a),
            super::estimate::estimate_up(b),
        );
        let shared = super::estimate::pool(&ea, &eb);
        let est = vec![ea, eb, shared];
        // A weak "auto" estimate gives way: to a search (`search_if_weak`), else to `weak`.
        let pick = |x: &Option<Up>, own: &UpEstimate, search_if_weak: bool| {
            if *x != Some(Up::Auto) {
                return *x;
            }
            let e = if self.pooled { &est[2] } else { own };
            if !e.is_weak() {
                Some(Up::Axis(e.axis))
            } else if search_if_weak {
                None
            } else {
                Some(Up::Axis(self.weak.unwrap_or(e.axis)))
            }
        };
        let choice = UpChoice {
            a: pick(&self.a, &est[0], false),
            b: pick(&self.b, &est[1], self.search_weak_b),
            pooled: self.pooled,
            weak: self.weak,
            search_weak_b: self.search_weak_b,
        };
        (choice, est)
    }
}
