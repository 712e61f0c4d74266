//! The six axis-aligned up directions a mesh file may use, and the rotation that stands a shape on
//! +y (the up axis the renderer and the ViT expect).

use std::fmt;
use std::str::FromStr;

/// A row-major 3×3 rotation (single precision, as the renderer takes it).
pub type Rotation = [[f32; 3]; 3];

/// One of ±x, ±y, ±z as a shape's up direction; written "+y", "-z", … in files and reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum UpAxis {
    PosY,
    NegY,
    PosZ,
    NegZ,
    PosX,
    NegX,
}

impl UpAxis {
    /// Every axis, in the order the orientation search and the ground-support estimate try them
    /// (ties go to the earlier one: +y first).
    pub const ALL: [UpAxis; 6] = [
        UpAxis::PosY,
        UpAxis::NegY,
        UpAxis::PosZ,
        UpAxis::NegZ,
        UpAxis::PosX,
        UpAxis::NegX,
    ];

    pub fn name(self) -> &'static str {
        match self {
            UpAxis::PosY => "+y",
            UpAxis::NegY => "-y",
            UpAxis::PosZ => "+z",
            UpAxis::NegZ => "-z",
            UpAxis::PosX => "+x",
            UpAxis::NegX => "-x",
        }
    }

    /// The unit direction.
    pub fn direction(self) -> [f64; 3] {
        match self {
            UpAxis::PosY => [0.0, 1.0, 0.0],
            UpAxis::NegY => [0.0, -1.0, 0.0],
            UpAxis::PosZ => [0.0, 0.0, 1.0],
            UpAxis::NegZ => [0.0, 0.0, -1.0],
            UpAxis::PosX => [1.0, 0.0, 0.0],
            UpAxis::NegX => [-1.0, 0.0, 0.0],
        }
    }

    /// The rotation that turns this axis into +y (a quarter or half turn about x or z).
    pub fn rotation(self) -> Rotation {
        let about_x = |deg: f32| {
            let (s, c) = deg.to_radians().sin_cos();
            [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
        };
        let about_z = |deg: f32| {
            let (s, c) = deg.to_radians().sin_cos();
            [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
        };
        match self {
            UpAxis::PosY => [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            UpAxis::NegY => about_x(180.0),
            UpAxis::PosZ => about_x(-90.0),
            UpAxis::NegZ => about_x(90.0),
            UpAxis::PosX => about_z(90.0),
            UpAxis::NegX => about_z(-90.0),
        }
    }
}

impl fmt::Display for UpAxis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An axis name that is none of the six.
#[derive(Debug, thiserror::Error)]
#[error("up axis {0:?}: expected +y, -y, +z, -z, +x or -x")]
pub struct BadAxis(pub String);

impl FromStr for UpAxis {
    type Err = BadAxis;
    fn from_str(s: &str) -> Result<Self, BadAxis> {
        match s {
            "+y" | "y" => Ok(UpAxis::PosY),
            "-y" => Ok(UpAxis::NegY),
            "+z" | "z" => Ok(UpAxis::PosZ),
            "-z" => Ok(UpAxis::NegZ),
            "+x" | "x" => Ok(UpAxis::PosX),
            "-x" => Ok(UpAxis::NegX),
            _ => Err(BadAxis(s.to_string())),
        }
    }
}

impl serde::Serialize for UpAxis {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> serde::Deserialize<'de> for UpAxis {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_rotation_takes_its_axis_to_plus_y_and_names_round_trip() {
        for a in UpAxis::ALL {
            let r = a.rotation();
            let d = a.direction();
            let up: Vec<f64> = (0..3)
                .map(|i| (0..3).map(|j| r[i][j] as f64 * d[j]).sum())
                .collect();
            assert!(
                (up[0]).abs() < 1e-6 && (up[1] - 1.0).abs() < 1e-6 && up[2].abs() < 1e-6,
                "{a}: {up:?}"
            );
            assert_eq!(a.name().parse::<UpAxis>().expect("name"), a);
        }
        assert!("up".parse::<UpAxis>().is_err());
    }
}
