//! Forward dynamics of several trials at once, in structure-of-arrays form:
//! lane k of every number belongs to trial k, so one SIMD instruction does
//! the same step of the articulated-body algorithm for up to four patients
//! (`wide::f64x4`: 4 lanes of f64 on AVX2, 2 × SSE2 elsewhere, same results).
//!
//! One definition: [`aba_lanes`] is generic over the lane type, and the same
//! code with `V = f64` is the one-trial kernel. IEEE arithmetic is lane-wise
//! and nothing is fused or reordered, so lane k of a batch is bit-identical
//! to trial k run alone through the `f64` instance
//! (`crates/core/tests/lanes.rs`), and within 1e-12 of [`crate::aba`] (the
//! production kernel, nalgebra's operation order). Sines and cosines are
//! computed per lane by the same scalar `sin_cos` as everywhere else (a
//! vector polynomial would round differently).
//!
//! Scope (issue 19, goal 3): the kernel and its benchmark
//! (`cargo bench -p exorehab-core --bench lanes`). The lanes' models may
//! differ in every inertia and placement (each patient's truth model) but
//! share the robot's tree and joint axes; external wrenches are not taken
//! (a suite's trials have none but the camera tasks' payload, which is in
//! the model). The trial loop does not batch patients yet: that needs the
//! plant's non-idealities and the laws stepped in lockstep.

use std::ops::{Add, Div, Mul, Neg, Sub};

use wide::{f64x2, f64x4};

use crate::error::{Error, Result};
use crate::multibody::model::Model;

/// A lane type: `f64` (one trial), `f64x2`, `f64x4`.
pub trait Lane:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self> + Neg<Output = Self>
{
    /// Trials per value.
    const N: usize;
    /// Every lane `x`.
    fn splat(x: f64) -> Self;
    /// Lane k is `f(k)`.
    fn from_fn(f: impl FnMut(usize) -> f64) -> Self;
    /// Lane k.
    fn lane(self, k: usize) -> f64;
}

impl Lane for f64 {
    const N: usize = 1;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn from_fn(mut f: impl FnMut(usize) -> f64) -> Self {
        f(0)
    }
    #[inline(always)]
    fn lane(self, _: usize) -> f64 {
        self
    }
}

macro_rules! wide_lane {
    ($t:ty, $n:expr) => {
        impl Lane for $t {
            const N: usize = $n;
            #[inline(always)]
            fn splat(x: f64) -> Self {
                <$t>::splat(x)
            }
            #[inline(always)]
            fn from_fn(f: impl FnMut(usize) -> f64) -> Self {
                <$t>::from(std::array::from_fn::<f64, $n, _>(f))
            }
            #[inline(always)]
            fn lane(self, k: usize) -> f64 {
                self.to_array()[k]
            }
        }
    };
}
wide_lane!(f64x2, 2);
wide_lane!(f64x4, 4);

type V3<V> = [V; 3];
/// 3×3, row-major.
type M3<V> = [V; 9];
/// 6×6, row-major, `[linear; angular]`.
type M6<V> = [V; 36];

#[inline(always)]
fn cross<V: Lane>(a: &V3<V>, b: &V3<V>) -> V3<V> {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
#[inline(always)]
fn add3<V: Lane>(a: &V3<V>, b: &V3<V>) -> V3<V> {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline(always)]
fn scale3<V: Lane>(a: &V3<V>, s: V) -> V3<V> {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline(always)]
fn dot3<V: Lane>(a: &V3<V>, b: &V3<V>) -> V {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline(always)]
fn mat_vec<V: Lane>(m: &M3<V>, v: &V3<V>) -> V3<V> {
    [
        m[0] * v[0] + m[1] * v[1] + m[2] * v[2],
        m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
        m[6] * v[0] + m[7] * v[1] + m[8] * v[2],
    ]
}
#[inline(always)]
fn mat_mat<V: Lane>(a: &M3<V>, b: &M3<V>) -> M3<V> {
    std::array::from_fn(|k| {
        let (r, c) = (k / 3, k % 3);
        a[3 * r] * b[c] + a[3 * r + 1] * b[3 + c] + a[3 * r + 2] * b[6 + c]
    })
}

/// The lanes' models: per-lane placements and inertias, the shared tree and axes.
pub struct LaneModel<V: Lane> {
    parents: Vec<Option<usize>>,
    axes: Vec<[f64; 3]>,
    rot: Vec<M3<V>>,
    trans: Vec<V3<V>>,
    mass: Vec<V>,
    h: Vec<V3<V>>,
    i_o: Vec<M3<V>>,
    armature: Vec<V>,
    gravity: V3<V>,
}

impl<V: Lane> LaneModel<V> {
    /// One model per lane (`V::N` of them), all of one robot: the same tree
    /// and joint axes (each may have its own inertias and placements).
    pub fn new(models: &[&Model]) -> Result<LaneModel<V>> {
        if models.len() != V::N {
            return Err(Error::argument("models", format!("{} models for {} lanes", models.len(), V::N)));
        }
        let first = models[0];
        for m in models {
            let same = m.dof() == first.dof()
                && m.joints.iter().zip(&first.joints).all(|(a, b)| a.parent == b.parent && a.axis == b.axis);
            if !same {
                return Err(Error::argument(
                    "models",
                    format!("'{}' has another tree or joint axes than '{}'", m.name, first.name),
                ));
            }
        }
        let n = first.dof();
        let lane = |f: &dyn Fn(&Model) -> f64| V::from_fn(|k| f(models[k]));
        let mut lm = LaneModel {
            parents: first.joints.iter().map(|j| j.parent).collect(),
            axes: first.joints.iter().map(|j| [j.axis.x, j.axis.y, j.axis.z]).collect(),
            rot: Vec::with_capacity(n),
            trans: Vec::with_capacity(n),
            mass: Vec::with_capacity(n),
            h: Vec::with_capacity(n),
            i_o: Vec::with_capacity(n),
            armature: Vec::with_capacity(n),
            gravity: std::array::from_fn(|r| lane(&|m| m.gravity[r])),
        };
        for i in 0..n {
            lm.rot.push(std::array::from_fn(|k| lane(&|m| m.joints[i].placement.rot[(k / 3, k % 3)])));
            lm.trans.push(std::array::from_fn(|r| lane(&|m| m.joints[i].placement.trans[r])));
            lm.mass.push(lane(&|m| m.joints[i].body.mass));
            lm.h.push(std::array::from_fn(|r| lane(&|m| m.joints[i].body.h[r])));
            lm.i_o.push(std::array::from_fn(|k| lane(&|m| m.joints[i].body.i_o[(k / 3, k % 3)])));
            lm.armature.push(lane(&|m| m.joints[i].drive.armature));
        }
        Ok(lm)
    }

    /// Degrees of freedom.
    pub fn dof(&self) -> usize {
        self.parents.len()
    }
}

/// Workspace of [`aba_lanes`] (allocated once).
pub struct LaneData<V: Lane> {
    o_rot: Vec<M3<V>>,
    o_trans: Vec<V3<V>>,
    s: Vec<[V; 6]>,
    v: Vec<[V; 6]>,
    a: Vec<[V; 6]>,
    ia: Vec<M6<V>>,
    pa: Vec<[V; 6]>,
    u: Vec<[V; 6]>,
    d: Vec<V>,
    uu: Vec<V>,
    qdd: Vec<V>,
}

impl<V: Lane> LaneData<V> {
    /// A workspace for `model`.
    pub fn new(model: &LaneModel<V>) -> LaneData<V> {
        let n = model.dof();
        let z = V::splat(0.0);
        LaneData {
            o_rot: vec![[z; 9]; n],
            o_trans: vec![[z; 3]; n],
            s: vec![[z; 6]; n],
            v: vec![[z; 6]; n],
            a: vec![[z; 6]; n],
            ia: vec![[z; 36]; n],
            pa: vec![[z; 6]; n],
            u: vec![[z; 6]; n],
            d: vec![z; n],
            uu: vec![z; n],
            qdd: vec![z; n],
        }
    }
}

/// Rotation of joint i's placement by `qi` about its axis (per lane).
#[inline(always)]
fn joint_rot<V: Lane>(p: &M3<V>, axis: &[f64; 3], qi: V) -> M3<V> {
    let (mut sl, mut cl) = ([0.0; 4], [0.0; 4]);
    for k in 0..V::N {
        (sl[k], cl[k]) = qi.lane(k).sin_cos();
    }
    let (s, c) = (V::from_fn(|k| sl[k]), V::from_fn(|k| cl[k]));
    let [x, y, z] = *axis;
    let mix = |a: usize, b: usize, sign: f64| {
        let s = s * V::splat(sign);
        let mut r = *p;
        for row in 0..3 {
            let (ca, cb) = (p[3 * row + a], p[3 * row + b]);
            r[3 * row + a] = ca * c + cb * s;
            r[3 * row + b] = cb * c - ca * s;
        }
        r
    };
    if x == 0.0 && y == 0.0 {
        mix(0, 1, z)
    } else if y == 0.0 && z == 0.0 {
        mix(1, 2, x)
    } else if x == 0.0 && z == 0.0 {
        mix(2, 0, y)
    } else {
        // Rodrigues: R = 1 + s K + (1 − c) K², K = [axis]×.
        let k: M3<V> = [0.0, -z, y, z, 0.0, -x, -y, x, 0.0].map(V::splat);
        let k2 = mat_mat(&k, &k);
        let one_c = V::splat(1.0) - c;
        let r: M3<V> = std::array::from_fn(|i| V::splat(if i % 4 == 0 { 1.0 } else { 0.0 }) + s * k[i] + one_c * k2[i]);
        mat_mat(p, &r)
    }
}

/// Forward dynamics q̈ of every lane (world-frame articulated-body algorithm,
/// as [`crate::aba`], without external wrenches). `q`, `qd`, `tau`: one lane
/// value per joint. A lane whose mass matrix is singular is an error naming it.
pub fn aba_lanes<'d, V: Lane>(
    m: &LaneModel<V>,
    d: &'d mut LaneData<V>,
    q: &[V],
    qd: &[V],
    tau: &[V],
) -> Result<&'d [V]> {
    let n = m.dof();
    if q.len() != n || qd.len() != n || tau.len() != n || d.qdd.len() != n {
        return Err(Error::argument("q", format!("q, qd, tau and the workspace must have {n} joints")));
    }
    // Kinematics, world motion subspaces, velocities; pass 1.
    for i in 0..n {
        let rot_l = joint_rot(&m.rot[i], &m.axes[i], q[i]);
        let (rot, trans) = match m.parents[i] {
            Some(p) => {
                let rp = d.o_rot[p];
                (mat_mat(&rp, &rot_l), add3(&mat_vec(&rp, &m.trans[i]), &d.o_trans[p]))
            }
            None => (rot_l, m.trans[i]),
        };
        let axis = m.axes[i].map(V::splat);
        let s_ang = mat_vec(&rot, &axis);
        let s_lin = cross(&trans, &s_ang);
        let s = [s_lin[0], s_lin[1], s_lin[2], s_ang[0], s_ang[1], s_ang[2]];
        let vp = m.parents[i].map_or([V::splat(0.0); 6], |p| d.v[p]);
        let v: [V; 6] = std::array::from_fn(|k| vp[k] + s[k] * qd[i]);
        let (vl, va) = ([v[0], v[1], v[2]], [v[3], v[4], v[5]]);
        // ds = v ×m s; a_i = ds q̇_i.
        let ds_l = add3(&cross(&va, &s_lin), &cross(&vl, &s_ang));
        let ds_a = cross(&va, &s_ang);
        d.a[i] = [ds_l[0], ds_l[1], ds_l[2], ds_a[0], ds_a[1], ds_a[2]].map(|x| x * qd[i]);
        // World inertia (closed form, as Inertia::transformed).
        let mass = m.mass[i];
        let hr = mat_vec(&rot, &m.h[i]);
        let a_ri = mat_mat(&rot, &m.i_o[i]);
        let rir = |r: usize, c: usize| {
            a_ri[3 * r] * rot[3 * c] + a_ri[3 * r + 1] * rot[3 * c + 1] + a_ri[3 * r + 2] * rot[3 * c + 2]
        };
        let p = trans;
        let diag = V::splat(2.0) * dot3(&hr, &p) + mass * dot3(&p, &p);
        let off = |r: usize, c: usize| -(p[r] * hr[c] + hr[r] * p[c]) - mass * p[r] * p[c];
        let (xx, yy, zz) = (rir(0, 0) + diag + off(0, 0), rir(1, 1) + diag + off(1, 1), rir(2, 2) + diag + off(2, 2));
        let (xy, xz, yz) = (rir(0, 1) + off(0, 1), rir(0, 2) + off(0, 2), rir(1, 2) + off(1, 2));
        let io: M3<V> = [xx, xy, xz, xy, yy, yz, xz, yz, zz];
        let h: V3<V> = add3(&hr, &scale3(&p, mass));
        // Momentum I v and bias p = v ×f (I v).
        let f_lin = add3(&scale3(&vl, mass), &cross(&h, &va).map(|x| -x));
        let f_ang = add3(&mat_vec(&io, &va), &cross(&h, &vl));
        let pl = cross(&va, &f_lin);
        let pa = add3(&cross(&va, &f_ang), &cross(&vl, &f_lin));
        d.pa[i] = [pl[0], pl[1], pl[2], pa[0], pa[1], pa[2]];
        // 6×6: [m 1, −[h]×; [h]×, I].
        let z = V::splat(0.0);
        d.ia[i] = [
            mass, z, z, z, h[2], -h[1], //
            z, mass, z, -h[2], z, h[0], //
            z, z, mass, h[1], -h[0], z, //
            z, -h[2], h[1], io[0], io[1], io[2], //
            h[2], z, -h[0], io[3], io[4], io[5], //
            -h[1], h[0], z, io[6], io[7], io[8],
        ];
        d.o_rot[i] = rot;
        d.o_trans[i] = trans;
        d.s[i] = s;
        d.v[i] = v;
    }
    // Pass 2: articulated inertias, leaves to root.
    for i in (0..n).rev() {
        let (s, ia) = (d.s[i], d.ia[i]);
        let u: [V; 6] = std::array::from_fn(|r| (0..6).fold(V::splat(0.0), |acc, c| acc + ia[6 * r + c] * s[c]));
        let di = (0..6).fold(V::splat(0.0), |acc, k| acc + s[k] * u[k]) + m.armature[i];
        for k in 0..V::N {
            let scale = (0..6).map(|r| ia[7 * r].lane(k).abs()).fold(0.0, f64::max);
            let dk = di.lane(k);
            if !(dk > 1e-13 * scale && dk.is_finite()) {
                return Err(Error::Numerical(format!(
                    "forward dynamics (lane {k}): the mass matrix is singular at joint {i}"
                )));
            }
        }
        let uu = tau[i] - (0..6).fold(V::splat(0.0), |acc, k| acc + s[k] * d.pa[i][k]);
        d.u[i] = u;
        d.d[i] = di;
        d.uu[i] = uu;
        if let Some(p) = m.parents[i] {
            let ia2: M6<V> = std::array::from_fn(|k| ia[k] - u[k / 6] * (u[k % 6] / di));
            let ai = d.a[i];
            let pa2: [V; 6] = std::array::from_fn(|r| {
                d.pa[i][r] + (0..6).fold(V::splat(0.0), |acc, c| acc + ia2[6 * r + c] * ai[c]) + u[r] * (uu / di)
            });
            for k in 0..36 {
                d.ia[p][k] = d.ia[p][k] + ia2[k];
            }
            for k in 0..6 {
                d.pa[p][k] = d.pa[p][k] + pa2[k];
            }
        }
    }
    // Pass 3: accelerations, root to leaves.
    let z = V::splat(0.0);
    let a0 = [-m.gravity[0], -m.gravity[1], -m.gravity[2], z, z, z];
    for i in 0..n {
        let ap = m.parents[i].map_or(a0, |p| d.a[p]);
        let a: [V; 6] = std::array::from_fn(|k| ap[k] + d.a[i][k]);
        let qdd = (d.uu[i] - (0..6).fold(V::splat(0.0), |acc, k| acc + d.u[i][k] * a[k])) / d.d[i];
        d.qdd[i] = qdd;
        d.a[i] = std::array::from_fn(|k| a[k] + d.s[i][k] * qdd);
    }
    Ok(&d.qdd)
}
