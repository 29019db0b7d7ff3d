//! Spatial algebra (Featherstone), in Pinocchio's conventions:
//! a motion or force 6-vector is stored as `[linear; angular]`, and a placement
//! `SE3 { rot, trans }` maps coordinates of a child frame into its parent,
//! `p_parent = rot * p_child + trans`.
//!
//! Everything here is fixed-size and lives on the stack: no allocation.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// Skew-symmetric matrix `[v]×` with `[v]× w = v × w`.
#[inline]
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// A rigid placement (rotation + translation) of a child frame in its parent.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SE3 {
    /// Rotation matrix: child-frame axes expressed in the parent frame.
    pub rot: Matrix3<f64>,
    /// Position of the child-frame origin in the parent frame, m.
    pub trans: Vector3<f64>,
}

impl SE3 {
    /// The identity placement (child frame coincides with the parent).
    pub fn identity() -> Self {
        Self { rot: Matrix3::identity(), trans: Vector3::zeros() }
    }

    /// From rotation `rot` and translation `trans` (m).
    pub fn new(rot: Matrix3<f64>, trans: Vector3<f64>) -> Self {
        Self { rot, trans }
    }

    /// Rotation by `angle` about the unit `axis` (Rodrigues), no translation.
    pub fn from_axis_angle(axis: &Vector3<f64>, angle: f64) -> Self {
        Self { rot: axis_angle(axis, angle), trans: Vector3::zeros() }
    }

    /// URDF `<origin xyz rpy>`: R = Rz(yaw)·Ry(pitch)·Rx(roll).
    pub fn from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Self {
        Self { rot: rpy_to_rot(rpy), trans: Vector3::new(xyz[0], xyz[1], xyz[2]) }
    }

    /// `self ∘ other`: placement of `other`'s child in `self`'s parent.
    #[inline]
    pub fn compose(&self, other: &SE3) -> SE3 {
        SE3 { rot: self.rot * other.rot, trans: self.rot * other.trans + self.trans }
    }

    /// Inverse placement: the parent in the child frame.
    pub fn inverse(&self) -> SE3 {
        let rt = self.rot.transpose();
        SE3 { rot: rt, trans: -(rt * self.trans) }
    }

    /// Homogeneous 4×4 matrix, row-major as `[[f64; 4]; 4]`.
    pub fn to_homogeneous(&self) -> [[f64; 4]; 4] {
        let mut m = [[0.0; 4]; 4];
        for (i, row) in m.iter_mut().enumerate().take(3) {
            for (j, v) in row.iter_mut().enumerate().take(3) {
                *v = self.rot[(i, j)];
            }
            row[3] = self.trans[i];
        }
        m[3][3] = 1.0;
        m
    }

    /// Express a motion given in the child frame in the parent frame.
    #[inline]
    pub fn act_motion(&self, m: &Motion) -> Motion {
        let ang = self.rot * m.ang;
        Motion { lin: self.rot * m.lin + self.trans.cross(&ang), ang }
    }

    /// Express a motion given in the parent frame in the child frame.
    #[inline]
    pub fn act_inv_motion(&self, m: &Motion) -> Motion {
        let rt = self.rot.transpose();
        Motion { lin: rt * (m.lin - self.trans.cross(&m.ang)), ang: rt * m.ang }
    }

    /// Express a force given in the child frame in the parent frame.
    #[inline]
    pub fn act_force(&self, f: &Force) -> Force {
        let lin = self.rot * f.lin;
        Force { lin, ang: self.rot * f.ang + self.trans.cross(&lin) }
    }

    /// Express a force given in the parent frame in the child frame.
    #[inline]
    pub fn act_inv_force(&self, f: &Force) -> Force {
        let rt = self.rot.transpose();
        Force { lin: rt * f.lin, ang: rt * (f.ang - self.trans.cross(&f.lin)) }
    }

    /// 6×6 matrix of `act_motion` (the adjoint), `[linear; angular]` ordering.
    pub fn motion_matrix(&self) -> Matrix6<f64> {
        let mut x = Matrix6::zeros();
        x.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.rot);
        x.fixed_view_mut::<3, 3>(0, 3).copy_from(&(skew(&self.trans) * self.rot));
        x.fixed_view_mut::<3, 3>(3, 3).copy_from(&self.rot);
        x
    }
}

/// Rodrigues' formula for a unit axis.
#[inline]
pub fn axis_angle(axis: &Vector3<f64>, angle: f64) -> Matrix3<f64> {
    let (s, c) = angle.sin_cos();
    let k = skew(axis);
    Matrix3::identity() + k * s + k * k * (1.0 - c)
}

/// URDF roll-pitch-yaw (fixed axes X, Y, Z): R = Rz(y)·Ry(p)·Rx(r).
pub fn rpy_to_rot(rpy: [f64; 3]) -> Matrix3<f64> {
    let (sr, cr) = rpy[0].sin_cos();
    let (sp, cp) = rpy[1].sin_cos();
    let (sy, cy) = rpy[2].sin_cos();
    Matrix3::new(
        cy * cp,
        cy * sp * sr - sy * cr,
        cy * sp * cr + sy * sr,
        sy * cp,
        sy * sp * sr + cy * cr,
        sy * sp * cr - cy * sr,
        -sp,
        cp * sr,
        cp * cr,
    )
}

/// Inverse of [`rpy_to_rot`]; pitch in [−π/2, π/2].
pub fn rot_to_rpy(r: &Matrix3<f64>) -> [f64; 3] {
    let pitch = (-r[(2, 0)]).clamp(-1.0, 1.0).asin();
    if r[(2, 0)].abs() < 1.0 - 1e-12 {
        [r[(2, 1)].atan2(r[(2, 2)]), pitch, r[(1, 0)].atan2(r[(0, 0)])]
    } else {
        // Gimbal lock: only roll ± yaw is defined; put it all in yaw.
        [0.0, pitch, (-r[(0, 1)]).atan2(r[(1, 1)])]
    }
}

/// Spatial motion (twist or acceleration): linear part at the frame origin.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Motion {
    /// Linear part, at the frame origin (m/s for a twist).
    pub lin: Vector3<f64>,
    /// Angular part (rad/s for a twist).
    pub ang: Vector3<f64>,
}

impl Motion {
    /// The zero motion.
    pub const fn zero() -> Self {
        Motion { lin: Vector3::new(0.0, 0.0, 0.0), ang: Vector3::new(0.0, 0.0, 0.0) }
    }

    /// From linear part `lin` and angular part `ang`.
    pub fn new(lin: Vector3<f64>, ang: Vector3<f64>) -> Self {
        Self { lin, ang }
    }

    /// Both parts multiplied by `s`.
    #[inline]
    pub fn scale(&self, s: f64) -> Motion {
        Motion { lin: self.lin * s, ang: self.ang * s }
    }

    /// Sum `self + o` (both in the same frame).
    #[inline]
    pub fn add(&self, o: &Motion) -> Motion {
        Motion { lin: self.lin + o.lin, ang: self.ang + o.ang }
    }

    /// Motion cross product `self × m` (derivative of `m` in a frame moving with `self`).
    #[inline]
    pub fn cross_motion(&self, m: &Motion) -> Motion {
        Motion { lin: self.ang.cross(&m.lin) + self.lin.cross(&m.ang), ang: self.ang.cross(&m.ang) }
    }

    /// Dual cross product `self ×* f`.
    #[inline]
    pub fn cross_force(&self, f: &Force) -> Force {
        Force { lin: self.ang.cross(&f.lin), ang: self.ang.cross(&f.ang) + self.lin.cross(&f.lin) }
    }

    /// Pairing `self · f` with a force (power, W, for a twist and a wrench).
    #[inline]
    pub fn dot(&self, f: &Force) -> f64 {
        self.lin.dot(&f.lin) + self.ang.dot(&f.ang)
    }

    /// As a 6-vector `[linear; angular]`.
    #[inline]
    pub fn to_vector(&self) -> Vector6<f64> {
        Vector6::new(self.lin.x, self.lin.y, self.lin.z, self.ang.x, self.ang.y, self.ang.z)
    }

    /// From a 6-vector `[linear; angular]`.
    #[inline]
    pub fn from_vector(v: &Vector6<f64>) -> Motion {
        Motion { lin: Vector3::new(v[0], v[1], v[2]), ang: Vector3::new(v[3], v[4], v[5]) }
    }

    /// 6×6 matrix of `m ↦ self × m`.
    pub fn cross_matrix(&self) -> Matrix6<f64> {
        let mut x = Matrix6::zeros();
        let w = skew(&self.ang);
        x.fixed_view_mut::<3, 3>(0, 0).copy_from(&w);
        x.fixed_view_mut::<3, 3>(0, 3).copy_from(&skew(&self.lin));
        x.fixed_view_mut::<3, 3>(3, 3).copy_from(&w);
        x
    }
}

/// Spatial force (wrench): torque about the frame origin.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Force {
    /// Force, N.
    pub lin: Vector3<f64>,
    /// Torque about the frame origin, N·m.
    pub ang: Vector3<f64>,
}

impl Force {
    /// The zero force.
    pub const fn zero() -> Self {
        Force { lin: Vector3::new(0.0, 0.0, 0.0), ang: Vector3::new(0.0, 0.0, 0.0) }
    }

    /// Sum `self + o` (both in the same frame).
    #[inline]
    pub fn add(&self, o: &Force) -> Force {
        Force { lin: self.lin + o.lin, ang: self.ang + o.ang }
    }

    /// Difference `self − o` (both in the same frame).
    #[inline]
    pub fn sub(&self, o: &Force) -> Force {
        Force { lin: self.lin - o.lin, ang: self.ang - o.ang }
    }

    /// As a 6-vector `[force; torque]`.
    #[inline]
    pub fn to_vector(&self) -> Vector6<f64> {
        Vector6::new(self.lin.x, self.lin.y, self.lin.z, self.ang.x, self.ang.y, self.ang.z)
    }

    /// From a 6-vector `[force; torque]`.
    #[inline]
    pub fn from_vector(v: &Vector6<f64>) -> Force {
        Force { lin: Vector3::new(v[0], v[1], v[2]), ang: Vector3::new(v[3], v[4], v[5]) }
    }
}

/// Spatial inertia about a frame origin, stored linearly in the ten inertial
/// parameters: mass `m`, first moment `h = m·c` and rotational inertia `i_o`
/// about the frame origin (not the centre of mass). Sums and the regressor are
/// then plain linear algebra.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Inertia {
    /// Mass m, kg.
    pub mass: f64,
    /// First moment `h = m·c`, c the centre of mass in this frame, kg·m.
    pub h: Vector3<f64>,
    /// Rotational inertia about the frame origin, kg·m².
    pub i_o: Matrix3<f64>,
}

impl Inertia {
    /// The inertia of no body (all parameters zero).
    pub fn zero() -> Self {
        Inertia { mass: 0.0, h: Vector3::zeros(), i_o: Matrix3::zeros() }
    }

    /// From mass, centre of mass `com` and inertia `i_com` about the COM, all
    /// in the same frame.
    pub fn from_com(mass: f64, com: Vector3<f64>, i_com: Matrix3<f64>) -> Self {
        let sc = skew(&com);
        Inertia { mass, h: com * mass, i_o: i_com - sc * sc * mass }
    }

    /// Centre of mass (zero for a massless body).
    pub fn com(&self) -> Vector3<f64> {
        if self.mass > 0.0 {
            self.h / self.mass
        } else {
            Vector3::zeros()
        }
    }

    /// Rotational inertia about the centre of mass.
    pub fn i_com(&self) -> Matrix3<f64> {
        let c = self.com();
        let sc = skew(&c);
        self.i_o + sc * sc * self.mass
    }

    /// Inertia of the two bodies together (both in the same frame).
    #[inline]
    pub fn add(&self, o: &Inertia) -> Inertia {
        Inertia { mass: self.mass + o.mass, h: self.h + o.h, i_o: self.i_o + o.i_o }
    }

    /// The same inertia expressed in the parent frame of placement `x`.
    #[inline]
    pub fn transformed(&self, x: &SE3) -> Inertia {
        // I' = R I Rᵀ − [Rh]×[p]× − [p]×[Rh]× − m [p]×[p]×, in closed form:
        // [a]×[b]× = b aᵀ − (a·b) 1, so the last three terms are
        // 2(Rh·p) 1 − p(Rh)ᵀ − (Rh)pᵀ + m(|p|² 1 − p pᵀ), all symmetric. Only
        // the upper triangle is computed (the result is symmetric by
        // construction; the 3×3 products of the skew form cost 81
        // multiplications more and 7.6 % of a suite trial, issue 19).
        let (r, p) = (&x.rot, &x.trans);
        let hr = r * self.h;
        // R I Rᵀ through A = R I (I symmetric), upper triangle of A Rᵀ.
        let a = r * self.i_o;
        let rir = |i: usize, j: usize| a[(i, 0)] * r[(j, 0)] + a[(i, 1)] * r[(j, 1)] + a[(i, 2)] * r[(j, 2)];
        let m = self.mass;
        let diag = 2.0 * hr.dot(p) + m * p.norm_squared();
        let off = |i: usize, j: usize| -(p[i] * hr[j] + hr[i] * p[j]) - m * p[i] * p[j];
        let (xx, yy, zz) = (rir(0, 0) + diag + off(0, 0), rir(1, 1) + diag + off(1, 1), rir(2, 2) + diag + off(2, 2));
        let (xy, xz, yz) = (rir(0, 1) + off(0, 1), rir(0, 2) + off(0, 2), rir(1, 2) + off(1, 2));
        let i_o = Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz);
        Inertia { mass: m, h: hr + p * m, i_o }
    }

    /// Momentum `I·v`.
    #[inline]
    pub fn mul_motion(&self, v: &Motion) -> Force {
        Force { lin: v.lin * self.mass - self.h.cross(&v.ang), ang: self.i_o * v.ang + self.h.cross(&v.lin) }
    }

    /// Ten dynamic parameters in Pinocchio's order:
    /// `[m, mcx, mcy, mcz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]` (inertia about the origin).
    pub fn to_parameters(&self) -> [f64; 10] {
        let i = &self.i_o;
        [self.mass, self.h.x, self.h.y, self.h.z, i[(0, 0)], i[(0, 1)], i[(1, 1)], i[(0, 2)], i[(1, 2)], i[(2, 2)]]
    }

    /// Inverse of [`Inertia::to_parameters`].
    pub fn from_parameters(p: &[f64; 10]) -> Inertia {
        Inertia {
            mass: p[0],
            h: Vector3::new(p[1], p[2], p[3]),
            i_o: Matrix3::new(p[4], p[5], p[7], p[5], p[6], p[8], p[7], p[8], p[9]),
        }
    }

    /// 6×6 matrix form, `[linear; angular]` ordering.
    pub fn matrix(&self) -> Matrix6<f64> {
        let mut m = Matrix6::zeros();
        let sh = skew(&self.h);
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&(Matrix3::identity() * self.mass));
        m.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-sh));
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(&sh);
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&self.i_o);
        m
    }
}

/// A 6×6 spatial inertia-like matrix (e.g. an articulated-body inertia) of a
/// child frame, expressed in the parent frame of placement `x`: `Xᵀ·I·X` with
/// X the motion map parent → child. Done in 3×3 blocks — with
/// `I = [[A, B], [Bᵀ, D]]`, rotated blocks `A' = R A Rᵀ` (and B', D') and
/// `P = [p]×`: `[[A', B' − A'P], [·, D' − P A' P + P B' − B'ᵀ P]]` — which
/// costs about half the two 6×6 products.
pub fn congruence_to_parent(i: &Matrix6<f64>, x: &SE3) -> Matrix6<f64> {
    let r = &x.rot;
    let rt = r.transpose();
    let a = r * i.fixed_view::<3, 3>(0, 0) * rt;
    let b = r * i.fixed_view::<3, 3>(0, 3) * rt;
    let d = r * i.fixed_view::<3, 3>(3, 3) * rt;
    let p = skew(&x.trans);
    let ap = a * p;
    let pb = p * b;
    let b_new = b - ap;
    let d_new = d - p * ap + pb + pb.transpose();
    let mut out = Matrix6::zeros();
    out.fixed_view_mut::<3, 3>(0, 0).copy_from(&a);
    out.fixed_view_mut::<3, 3>(0, 3).copy_from(&b_new);
    out.fixed_view_mut::<3, 3>(3, 0).copy_from(&b_new.transpose());
    out.fixed_view_mut::<3, 3>(3, 3).copy_from(&d_new);
    out
}

/// 6×6 matrix of `v ↦ v ×* f` for a fixed force `f`; it is skew-symmetric.
pub fn force_cross_matrix(f: &Force) -> Matrix6<f64> {
    let mut x = Matrix6::zeros();
    let sl = -skew(&f.lin);
    x.fixed_view_mut::<3, 3>(0, 3).copy_from(&sl);
    x.fixed_view_mut::<3, 3>(3, 0).copy_from(&sl);
    x.fixed_view_mut::<3, 3>(3, 3).copy_from(&(-skew(&f.ang)));
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_se3() -> SE3 {
        SE3::from_xyz_rpy([0.3, -0.2, 0.5], [0.4, -1.1, 2.0])
    }

    #[test]
    fn rpy_round_trip() {
        let r = rpy_to_rot([0.4, -1.1, 2.0]);
        let back = rot_to_rpy(&r);
        assert!((rpy_to_rot(back) - r).norm() < 1e-12);
    }

    #[test]
    fn motion_force_duality_is_preserved_by_placements() {
        let x = sample_se3();
        let m = Motion::new(Vector3::new(1.0, 2.0, 3.0), Vector3::new(-0.5, 0.2, 0.9));
        let f = Force { lin: Vector3::new(0.3, -2.0, 1.0), ang: Vector3::new(0.1, 0.7, -0.4) };
        // Power is frame independent.
        let p_child = m.dot(&f);
        let p_parent = x.act_motion(&m).dot(&x.act_force(&f));
        assert!((p_child - p_parent).abs() < 1e-12);
        let back = x.act_inv_motion(&x.act_motion(&m));
        assert!((back.to_vector() - m.to_vector()).norm() < 1e-12);
        let fb = x.act_inv_force(&x.act_force(&f));
        assert!((fb.to_vector() - f.to_vector()).norm() < 1e-12);
        assert!((x.motion_matrix() * m.to_vector() - x.act_motion(&m).to_vector()).norm() < 1e-12);
    }

    #[test]
    fn inertia_transform_matches_matrix_congruence() {
        let x = sample_se3();
        let i = Inertia::from_com(
            2.0,
            Vector3::new(0.1, 0.05, -0.2),
            Matrix3::new(0.03, 0.001, 0.0, 0.001, 0.02, 0.002, 0.0, 0.002, 0.01),
        );
        // I_parent = X^-T I_child X^-1 with X the motion matrix of x.
        let xinv = x.inverse().motion_matrix();
        let expected = xinv.transpose() * i.matrix() * xinv;
        assert!((i.transformed(&x).matrix() - expected).norm() < 1e-12);
        let v = Motion::new(Vector3::new(1.0, 2.0, 3.0), Vector3::new(-0.5, 0.2, 0.9));
        assert!((i.mul_motion(&v).to_vector() - i.matrix() * v.to_vector()).norm() < 1e-12);
        let p = i.to_parameters();
        assert_eq!(Inertia::from_parameters(&p), i);
    }

    #[test]
    fn congruence_matches_explicit_products() {
        let x = sample_se3();
        let i = Inertia::from_com(
            2.0,
            Vector3::new(0.1, 0.05, -0.2),
            Matrix3::new(0.03, 0.001, 0.0, 0.001, 0.02, 0.002, 0.0, 0.002, 0.01),
        );
        let mut ia = i.matrix();
        let u = nalgebra::Vector6::new(0.3, -0.1, 0.2, 0.5, 0.4, -0.6);
        ia -= u * u.transpose() * 0.1; // an articulated inertia is a general symmetric matrix
        let xm = x.inverse().motion_matrix();
        let expected = xm.transpose() * ia * xm;
        assert!((congruence_to_parent(&ia, &x) - expected).norm() < 1e-12);
    }

    #[test]
    fn force_cross_matrix_is_skew_and_correct() {
        let f = Force { lin: Vector3::new(0.3, -2.0, 1.0), ang: Vector3::new(0.1, 0.7, -0.4) };
        let v = Motion::new(Vector3::new(1.0, 2.0, 3.0), Vector3::new(-0.5, 0.2, 0.9));
        let x = force_cross_matrix(&f);
        assert!((x + x.transpose()).norm() < 1e-15);
        assert!((x * v.to_vector() - v.cross_force(&f).to_vector()).norm() < 1e-12);
        assert!((v.cross_matrix() * v.to_vector()).norm() < 1e-12);
    }
}
