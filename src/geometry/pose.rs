//! Rigid transforms.
//!
//! Everything in jawkit that moves is rigid (the two jaws, the cameras), so one small type
//! carries every placement: a unit quaternion and a translation, composed like matrices.

use glam::{DMat3, DMat4, DQuat, DVec3};

/// A rigid transform `x ↦ R x + t` (rotation as a unit quaternion, translation in mm).
///
/// In jawkit a pose is always `T_a_from_b`: it maps coordinates of frame `b` into frame `a`
/// (for a mesh pose, `T_world_from_mesh`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Unit quaternion of the rotation.
    pub rotation: DQuat,
    /// Translation, applied after the rotation.
    pub translation: DVec3,
}

impl Default for Pose {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Pose {
    /// The identity transform.
    pub const IDENTITY: Pose = Pose {
        rotation: DQuat::IDENTITY,
        translation: DVec3::ZERO,
    };

    /// A pose from a rotation and a translation.
    pub fn new(rotation: DQuat, translation: DVec3) -> Self {
        Self {
            rotation,
            translation,
        }
    }

    /// A pose from a rotation matrix (must be orthonormal) and a translation.
    pub fn from_rotation_matrix(r: DMat3, translation: DVec3) -> Self {
        Self {
            rotation: DQuat::from_mat3(&r).normalize(),
            translation,
        }
    }

    /// The rotation as a 3x3 matrix.
    pub fn rotation_matrix(&self) -> DMat3 {
        DMat3::from_quat(self.rotation)
    }

    /// The 4x4 homogeneous matrix.
    pub fn to_mat4(&self) -> DMat4 {
        DMat4::from_rotation_translation(self.rotation, self.translation)
    }

    /// Applies the transform to a point.
    pub fn transform_point(&self, p: DVec3) -> DVec3 {
        self.rotation * p + self.translation
    }

    /// Applies only the rotation to a direction.
    pub fn transform_vector(&self, v: DVec3) -> DVec3 {
        self.rotation * v
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Pose {
        let r = self.rotation.conjugate();
        Pose {
            rotation: r,
            translation: -(r * self.translation),
        }
    }

    /// Composition `self ∘ other`: first `other`, then `self`.
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose {
            rotation: (self.rotation * other.rotation).normalize(),
            translation: self.rotation * other.translation + self.translation,
        }
    }
}

impl std::ops::Mul for Pose {
    type Output = Pose;
    fn mul(self, rhs: Pose) -> Pose {
        self.compose(&rhs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_composes_to_identity() {
        let p = Pose::new(
            DQuat::from_euler(glam::EulerRot::XYZ, 0.3, -0.2, 1.1),
            DVec3::new(1.0, -2.0, 3.5),
        );
        let q = p * p.inverse();
        assert!(q.translation.length() < 1e-12);
        assert!(q.rotation.angle_between(DQuat::IDENTITY) < 1e-12);
        let x = DVec3::new(0.5, 4.0, -1.0);
        assert!((p.inverse().transform_point(p.transform_point(x)) - x).length() < 1e-12);
    }
}
