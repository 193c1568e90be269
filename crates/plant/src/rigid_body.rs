//! Rigid-body dynamics of a serial chain of `N` revolute joints.
//!
//! The chain is described by, for each joint `i`, a fixed placement of its frame in the
//! previous link's frame (translation and rotation), the joint's rotation axis in its
//! own frame, and the rigid body that moves with it (mass, centre of mass and inertia
//! tensor about the centre of mass, in the link frame). With this data:
//!
//! - [`SerialChain::inverse_dynamics`] is the recursive Newton–Euler algorithm (RNEA;
//!   Luh, Walker & Paul 1980, as in Siciliano et al., *Robotics*, §7.5):
//!   `τ = M(q) q̈ + C(q, q̇) q̇ + g(q)`.
//! - [`SerialChain::mass_matrix`] is the composite-rigid-body algorithm (CRBA; Walker &
//!   Orin 1982), an independent route to `M(q)`.
//! - [`SerialChain::gravity`] is `g(q) = ∂V/∂q`, the torque that holds the chain still,
//!   and [`SerialChain::coriolis_matrix`] is the Christoffel-symbol `C(q, q̇)` for which
//!   `Ṁ − 2C` is skew-symmetric.
//!
//! Sizes are const generics and nothing allocates.

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// Where a joint sits on its parent link and how it turns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointFrame {
    /// Origin of the joint frame in the parent link's frame, m.
    pub origin: Vector3<f64>,
    /// Orientation of the joint frame in the parent link's frame (at q = 0).
    pub rotation: Matrix3<f64>,
    /// Unit rotation axis in the joint's own frame.
    pub axis: Vector3<f64>,
}

/// The rigid body carried by a joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkInertia {
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass in the link frame, m.
    pub com: Vector3<f64>,
    /// Inertia tensor about the centre of mass, in the link frame, kg·m².
    pub inertia: Matrix3<f64>,
}

impl LinkInertia {
    /// A solid cylinder of `mass`, `radius` and `length` along the link's x axis, with
    /// its centre of mass at `com`.
    pub fn cylinder_x(mass: f64, radius: f64, length: f64, com: Vector3<f64>) -> Self {
        let axial = 0.5 * mass * radius * radius;
        let transverse = mass * (3.0 * radius * radius + length * length) / 12.0;
        LinkInertia {
            mass,
            com,
            inertia: Matrix3::from_diagonal(&Vector3::new(axial, transverse, transverse)),
        }
    }

    /// This body with a point mass `m` rigidly added at `point` (link frame): the
    /// combined centre of mass and, by the parallel-axis theorem, the combined inertia
    /// about it.
    pub fn with_point_mass(&self, m: f64, point: &Vector3<f64>) -> Self {
        let total = self.mass + m;
        if total <= 0.0 {
            return *self;
        }
        let com = (self.com * self.mass + point * m) / total;
        let shift = |r: Vector3<f64>| Matrix3::identity() * r.dot(&r) - r * r.transpose();
        let inertia = self.inertia + shift(self.com - com) * self.mass + shift(point - com) * m;
        LinkInertia {
            mass: total,
            com,
            inertia,
        }
    }
}

/// Rotation by `angle` about the unit `axis` (Rodrigues).
pub fn axis_angle(axis: &Vector3<f64>, angle: f64) -> Matrix3<f64> {
    let (s, c) = libm::sincos(angle);
    let k = axis.cross_matrix();
    Matrix3::identity() + k * s + k * k * (1.0 - c)
}

/// `rotation · axis_angle(ẑ, angle)` with the products by the exact zeros and ones of
/// a rotation about z left out: 12 products instead of about 70, and every entry the
/// same number (`1 − (1 − cos)` is what Rodrigues' formula gives on the diagonal).
fn about_z(rotation: &Matrix3<f64>, angle: f64) -> Matrix3<f64> {
    let (s, c) = libm::sincos(angle);
    let cc = 1.0 - (1.0 - c);
    let (x, y) = (rotation.column(0), rotation.column(1));
    Matrix3::from_columns(&[
        x * cc + y * s,
        x * -s + y * cc,
        rotation.column(2).into_owned(),
    ])
}

/// A serial chain of `N` revolute joints in a uniform gravity field.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SerialChain<const N: usize> {
    /// Joint placements, base to tip.
    pub joints: [JointFrame; N],
    /// Link bodies, base to tip.
    pub links: [LinkInertia; N],
    /// Gravity in the base frame, m/s² (e.g. `(0, 0, −9.81)`).
    pub gravity: Vector3<f64>,
}

/// World (base-frame) pose of every link frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChainPoses<const N: usize> {
    /// Orientation of link `i` in the base frame.
    pub rotation: [Matrix3<f64>; N],
    /// Origin of link `i` in the base frame, m.
    pub origin: [Vector3<f64>; N],
}

impl<const N: usize> SerialChain<N> {
    /// Orientation of link `i` relative to link `i − 1`.
    fn local_rotation(&self, i: usize, q: f64) -> Matrix3<f64> {
        let joint = &self.joints[i];
        if joint.axis == Vector3::z() {
            about_z(&joint.rotation, q)
        } else {
            joint.rotation * axis_angle(&joint.axis, q)
        }
    }

    /// Every link's orientation relative to its parent at `q`.
    fn local_rotations(&self, q: &SVector<f64, N>) -> [Matrix3<f64>; N] {
        core::array::from_fn(|i| self.local_rotation(i, q[i]))
    }

    /// Forward kinematics: the base-frame pose of every link.
    pub fn poses(&self, q: &SVector<f64, N>) -> ChainPoses<N> {
        self.poses_with(&self.local_rotations(q))
    }

    /// [`Self::poses`] from the local rotations.
    fn poses_with(&self, local: &[Matrix3<f64>; N]) -> ChainPoses<N> {
        let mut rotation = [Matrix3::identity(); N];
        let mut origin = [Vector3::zeros(); N];
        let (mut r, mut p) = (Matrix3::identity(), Vector3::zeros());
        for i in 0..N {
            p += r * self.joints[i].origin;
            r *= local[i];
            rotation[i] = r;
            origin[i] = p;
        }
        ChainPoses { rotation, origin }
    }

    /// Base-frame position of `point` given in link `i`'s frame.
    pub fn point_position(
        &self,
        q: &SVector<f64, N>,
        i: usize,
        point: &Vector3<f64>,
    ) -> Vector3<f64> {
        let poses = self.poses(q);
        poses.origin[i] + poses.rotation[i] * point
    }

    /// Translational Jacobian (base frame, 3×N) of `point` fixed in link `i`'s frame,
    /// from the geometric rule `J_j = z_j × (p − o_j)` for every joint `j ≤ i`.
    pub fn point_jacobian(
        &self,
        q: &SVector<f64, N>,
        i: usize,
        point: &Vector3<f64>,
    ) -> SMatrix<f64, 3, N> {
        let poses = self.poses(q);
        let p = poses.origin[i] + poses.rotation[i] * point;
        let mut jac = SMatrix::<f64, 3, N>::zeros();
        for j in 0..=i {
            let z = poses.rotation[j] * self.joints[j].axis;
            jac.set_column(j, &z.cross(&(p - poses.origin[j])));
        }
        jac
    }

    /// Potential energy `V(q) = −Σ mᵢ gᵀ cᵢ(q)`, J (zero at the base origin).
    pub fn potential_energy(&self, q: &SVector<f64, N>) -> f64 {
        let poses = self.poses(q);
        (0..N)
            .map(|i| {
                let c = poses.origin[i] + poses.rotation[i] * self.links[i].com;
                -self.links[i].mass * self.gravity.dot(&c)
            })
            .sum()
    }

    /// Kinetic energy `½ q̇ᵀ M(q) q̇`, J.
    pub fn kinetic_energy(&self, q: &SVector<f64, N>, qd: &SVector<f64, N>) -> f64 {
        0.5 * qd.dot(&(self.mass_matrix(q) * qd))
    }

    /// Recursive Newton–Euler: the joint torques `τ = M q̈ + C q̇ + g·[with_gravity]`
    /// that produce accelerations `qdd` at `(q, qd)`.
    pub fn inverse_dynamics(
        &self,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        qdd: &SVector<f64, N>,
        with_gravity: bool,
    ) -> SVector<f64, N> {
        self.inverse_dynamics_with(&self.local_rotations(q), qd, qdd, with_gravity)
    }

    /// [`Self::inverse_dynamics`] from the local rotations at `q`.
    fn inverse_dynamics_with(
        &self,
        local: &[Matrix3<f64>; N],
        qd: &SVector<f64, N>,
        qdd: &SVector<f64, N>,
        with_gravity: bool,
    ) -> SVector<f64, N> {
        // Forward pass, every quantity in its own link frame.
        let mut rot = [Matrix3::identity(); N]; // R_i: frame i in frame i−1
        let mut f = [Vector3::zeros(); N];
        let mut n = [Vector3::zeros(); N];
        let mut w = Vector3::zeros();
        let mut wd = Vector3::zeros();
        // Gravity enters as an upward acceleration of the base.
        let mut a = if with_gravity {
            -self.gravity
        } else {
            Vector3::zeros()
        };
        for i in 0..N {
            let jf = &self.joints[i];
            let r = local[i];
            let rt = r.transpose();
            let z = jf.axis;
            // Origin acceleration of frame i (fixed offset on link i−1), then rotate.
            a = rt * (a + wd.cross(&jf.origin) + w.cross(&w.cross(&jf.origin)));
            let w_parent = rt * w;
            w = w_parent + z * qd[i];
            wd = rt * wd + z * qdd[i] + w_parent.cross(&(z * qd[i]));
            let link = &self.links[i];
            let ac = a + wd.cross(&link.com) + w.cross(&w.cross(&link.com));
            f[i] = ac * link.mass;
            n[i] = link.inertia * wd + w.cross(&(link.inertia * w));
            rot[i] = r;
        }
        // Backward pass: forces and moments about each joint origin.
        let mut tau = SVector::<f64, N>::zeros();
        let mut f_child = Vector3::zeros();
        let mut n_child = Vector3::zeros();
        for i in (0..N).rev() {
            let (fc, nc) = if i + 1 < N {
                let r = rot[i + 1];
                let fc = r * f_child;
                (fc, r * n_child + self.joints[i + 1].origin.cross(&fc))
            } else {
                (Vector3::zeros(), Vector3::zeros())
            };
            let fi = f[i] + fc;
            let ni = n[i] + nc + self.links[i].com.cross(&f[i]);
            tau[i] = ni.dot(&self.joints[i].axis);
            f_child = fi;
            n_child = ni;
        }
        tau
    }

    /// `g(q) = ∂V/∂q`: the torques that hold the chain still against gravity.
    pub fn gravity(&self, q: &SVector<f64, N>) -> SVector<f64, N> {
        let z = SVector::<f64, N>::zeros();
        self.inverse_dynamics(q, &z, &z, true)
    }

    /// `∂g_i/∂q_i` for every joint `i`, exactly: with `V = −Σ m_l g⃗·c_l`,
    /// `g_i = −g⃗·(z_i × p_i)` where `p_i = h_i − m_i o_i` is the first moment of links
    /// `i..N` about joint `i`'s origin; turning joint `i` turns `p_i` by `z_i × p_i`
    /// and moves neither `z_i` nor `o_i`, so `∂g_i/∂q_i = −g⃗·(z_i × (z_i × p_i))`.
    pub fn gravity_slopes(&self, q: &SVector<f64, N>) -> SVector<f64, N> {
        let poses = self.poses(q);
        let (m, h, _) = self.composites(&poses);
        let axes = self.world_axes(&poses);
        SVector::<f64, N>::from_fn(|i, _| {
            let z = axes[i];
            let p = h[i] - poses.origin[i] * m[i];
            -self.gravity.dot(&z.cross(&z.cross(&p)))
        })
    }

    /// `C(q, q̇) q̇`: Coriolis and centrifugal torques.
    pub fn coriolis_torque(&self, q: &SVector<f64, N>, qd: &SVector<f64, N>) -> SVector<f64, N> {
        self.inverse_dynamics(q, qd, &SVector::zeros(), false)
    }

    /// Composite-rigid-body algorithm: the joint-space mass matrix `M(q)`.
    pub fn mass_matrix(&self, q: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        self.mass_matrix_with(&self.poses(q))
    }

    /// Composite bodies `i..N` in base coordinates at `poses`: mass, first moment
    /// (mass · centre of mass) and inertia about the base origin.
    fn composites(
        &self,
        poses: &ChainPoses<N>,
    ) -> ([f64; N], [Vector3<f64>; N], [Matrix3<f64>; N]) {
        let mut m = [0.0; N];
        let mut h = [Vector3::zeros(); N];
        let mut ib = [Matrix3::zeros(); N];
        for i in (0..N).rev() {
            let l = &self.links[i];
            let r = poses.rotation[i];
            let c = poses.origin[i] + r * l.com;
            let about_origin = r * l.inertia * r.transpose()
                + (Matrix3::identity() * c.dot(&c) - c * c.transpose()) * l.mass;
            m[i] = l.mass;
            h[i] = c * l.mass;
            ib[i] = about_origin;
            if i + 1 < N {
                m[i] += m[i + 1];
                h[i] += h[i + 1];
                ib[i] += ib[i + 1];
            }
        }
        (m, h, ib)
    }

    /// Every joint's rotation axis in base coordinates at `poses`.
    fn world_axes(&self, poses: &ChainPoses<N>) -> [Vector3<f64>; N] {
        core::array::from_fn(|i| poses.rotation[i] * self.joints[i].axis)
    }

    /// [`Self::mass_matrix`] from the poses at `q`.
    fn mass_matrix_with(&self, poses: &ChainPoses<N>) -> SMatrix<f64, N, N> {
        let (m, h, ib) = self.composites(poses);
        let mut mm = SMatrix::<f64, N, N>::zeros();
        let z = self.world_axes(poses);
        for j in 0..N {
            let zj = z[j];
            let oj = poses.origin[j];
            // Spatial force (about the base origin) the composite body j.. needs for a
            // unit acceleration of joint j alone: motion ω = zj, v(origin) = oj × zj.
            let v0 = oj.cross(&zj);
            let force = v0 * m[j] + zj.cross(&h[j]);
            let moment = ib[j] * zj + h[j].cross(&v0);
            for i in 0..=j {
                let zi = z[i];
                let oi = poses.origin[i];
                // Torque about axis i through oi: zi · (moment − oi × force).
                let val = zi.dot(&(moment - oi.cross(&force)));
                mm[(i, j)] = val;
                mm[(j, i)] = val;
            }
        }
        mm
    }

    /// The partial derivatives `∂M/∂q_k` of the mass matrix, exactly, for every joint
    /// `k`.
    ///
    /// In spatial (Plücker) vectors about the base origin, `M_ij = S_iᵀ I_jᶜ S_j` for
    /// `i ≤ j`, with `S_i = (z_i, o_i × z_i)` joint `i`'s axis and `I_jᶜ` the composite
    /// inertia of links `j..N`. Turning joint `k` turns links `k..N` rigidly about
    /// `S_k`: a motion vector on them changes by `S_k × S`, a force by `S_k ×* F`, an
    /// inertia by `S_k ×* I − I S_k ×`. So `∂M_ij/∂q_k` is 0 for `k ≤ i` (everything in
    /// the product turns together), `S_i · (S_k ×* I_jᶜ S_j)` for `i < k ≤ j`, and
    /// `S_i · (S_k ×* I_kᶜ S_j) − S_i · I_kᶜ (S_k × S_j)` for `k > j`, where only the
    /// links from `k` on move.
    pub fn mass_matrix_partials(&self, q: &SVector<f64, N>) -> [SMatrix<f64, N, N>; N] {
        let poses = self.poses(q);
        let (m, h, ib) = self.composites(&poses);
        // Spatial axes (ω, v) and the composite inertias applied to a motion (ω, v):
        // the force (n, f) = (I ω + h × v, m v + ω × h), about the base origin.
        type Spatial = (Vector3<f64>, Vector3<f64>);
        let w = self.world_axes(&poses);
        let axes: [Spatial; N] = core::array::from_fn(|i| (w[i], poses.origin[i].cross(&w[i])));
        let inertia =
            |j: usize, (om, v): Spatial| (ib[j] * om + h[j].cross(&v), v * m[j] + om.cross(&h[j]));
        let cross_motion =
            |(w1, v1): Spatial, (w2, v2): Spatial| (w1.cross(&w2), w1.cross(&v2) + v1.cross(&w2));
        let cross_force =
            |(w1, v1): Spatial, (n, f): Spatial| (w1.cross(&n) + v1.cross(&f), w1.cross(&f));
        let dot = |(om, v): Spatial, (n, f): Spatial| om.dot(&n) + v.dot(&f);
        let mut d = [SMatrix::<f64, N, N>::zeros(); N];
        for j in 0..N {
            let sj = axes[j];
            let fj = inertia(j, sj);
            for i in 0..=j {
                let si = axes[i];
                for (k, dk) in d.iter_mut().enumerate().skip(i + 1) {
                    let sk = axes[k];
                    let val = if k <= j {
                        dot(si, cross_force(sk, fj))
                    } else {
                        dot(si, cross_force(sk, inertia(k, sj)))
                            - dot(si, inertia(k, cross_motion(sk, sj)))
                    };
                    dk[(i, j)] = val;
                    dk[(j, i)] = val;
                }
            }
        }
        d
    }

    /// Christoffel-symbol Coriolis matrix,
    /// `C_kj = Σ_i ½ (∂M_kj/∂q_i + ∂M_ki/∂q_j − ∂M_ij/∂q_k) q̇_i`, from the exact
    /// partial derivatives of [`Self::mass_matrix_partials`].
    pub fn coriolis_matrix(&self, q: &SVector<f64, N>, qd: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        christoffel(&self.mass_matrix_partials(q), qd)
    }

    /// Forward dynamics `q̈ = M⁻¹ (τ − C q̇ − g)`. Returns `None` if `M` is not
    /// positive definite (a malformed chain).
    pub fn forward_dynamics(
        &self,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        tau: &SVector<f64, N>,
    ) -> Option<SVector<f64, N>> {
        // The joints' rotations once, shared by Newton–Euler and the mass matrix.
        let local = self.local_rotations(q);
        let bias = self.inverse_dynamics_with(&local, qd, &SVector::zeros(), true);
        solve_spd(
            &self.mass_matrix_with(&self.poses_with(&local)),
            &(tau - bias),
        )
    }
}

/// The Christoffel-symbol Coriolis matrix from the partial derivatives `dm[i] = ∂M/∂q_i`:
/// `C_kj = Σ_i ½ (∂M_kj/∂q_i + ∂M_ki/∂q_j − ∂M_ij/∂q_k) q̇_i`.
pub fn christoffel<const N: usize>(
    dm: &[SMatrix<f64, N, N>; N],
    qd: &SVector<f64, N>,
) -> SMatrix<f64, N, N> {
    let mut c = SMatrix::<f64, N, N>::zeros();
    for k in 0..N {
        for j in 0..N {
            let mut s = 0.0;
            for i in 0..N {
                s += 0.5 * (dm[i][(k, j)] + dm[j][(k, i)] - dm[k][(i, j)]) * qd[i];
            }
            c[(k, j)] = s;
        }
    }
    c
}

/// `M⁻¹ b` for a symmetric positive definite `M` by its factor `M = L D Lᵀ` (`L` unit
/// lower triangular, lower triangle read), `None` if `M` is not positive definite.
/// One division per pivot and no square roots: at a chain's size a Cholesky factor's
/// chain of square roots and divisions costs more than the rest of the solve, and
/// nalgebra's `Cholesky` adds bookkeeping on top.
pub(crate) fn solve_spd<const N: usize>(
    m: &SMatrix<f64, N, N>,
    b: &SVector<f64, N>,
) -> Option<SVector<f64, N>> {
    solve_spd_decoupled::<N, 0>(m, b)
}

/// [`solve_spd`] for an `M` whose first `S` rows and columns are zero off the diagonal
/// (a yaw joint whose inertia nothing else shares): those entries are solved alone and
/// the factor of the rest starts at row `S`, so the chain of pivots is `S` divisions
/// shorter. The same operations as [`solve_spd`] on such an `M` less its products with
/// zeros, so the same numbers (but for the sign of a zero). `S` is a constant so that
/// the loops keep their fixed bounds (and are unrolled).
pub(crate) fn solve_spd_decoupled<const N: usize, const S: usize>(
    m: &SMatrix<f64, N, N>,
    b: &SVector<f64, N>,
) -> Option<SVector<f64, N>> {
    let mut l = [[0.0; N]; N];
    let (mut d, mut d_inv) = ([0.0; N], [0.0; N]);
    for j in 0..N {
        let mut dj = m[(j, j)];
        for k in j.min(S)..j {
            dj -= l[j][k] * l[j][k] * d[k];
        }
        if dj.is_nan() || dj <= 0.0 {
            return None;
        }
        d[j] = dj;
        d_inv[j] = 1.0 / dj;
        if j < S {
            continue;
        }
        for i in j + 1..N {
            let mut v = m[(i, j)];
            for k in S..j {
                v -= l[i][k] * l[j][k] * d[k];
            }
            l[i][j] = v * d_inv[j];
        }
    }
    // L y = b, then z = D⁻¹ y, then Lᵀ x = z.
    let mut x = *b;
    for i in S..N {
        for k in S..i {
            x[i] -= l[i][k] * x[k];
        }
    }
    for i in 0..N {
        x[i] *= d_inv[i];
    }
    for i in (S..N).rev() {
        for k in i + 1..N {
            x[i] -= l[k][i] * x[k];
        }
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Cholesky solve is nalgebra's to rounding on random SPD matrices, and refuses
    /// an indefinite one.
    #[test]
    fn solve_spd_is_the_cholesky_solve() {
        let mut seed = 1u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for _ in 0..200 {
            let g = SMatrix::<f64, 4, 4>::from_fn(|_, _| next());
            let m = g * g.transpose() + SMatrix::<f64, 4, 4>::identity() * 0.05;
            let b = SVector::<f64, 4>::from_fn(|_, _| next());
            let want = m.cholesky().unwrap().solve(&b);
            let got = solve_spd(&m, &b).unwrap();
            assert!(
                (got - want).amax() <= 1e-12 * want.amax(),
                "{got} vs {want}"
            );
            assert!((m * got - b).amax() <= 1e-12);
        }
        let indefinite = SMatrix::<f64, 2, 2>::new(1.0, 2.0, 2.0, 1.0);
        assert!(solve_spd(&indefinite, &SVector::<f64, 2>::new(1.0, 0.0)).is_none());
        let nan = SMatrix::<f64, 2, 2>::new(f64::NAN, 0.0, 0.0, 1.0);
        assert!(solve_spd(&nan, &SVector::<f64, 2>::new(1.0, 0.0)).is_none());
    }

    /// The rotation about z without its zero products is the general product to the
    /// bit (as numbers: a zero may differ in sign only), over a sweep of angles and a
    /// tilted joint frame.
    #[test]
    fn rotation_about_z_is_the_general_product() {
        let frames = [
            Matrix3::identity(),
            axis_angle(&Vector3::x(), core::f64::consts::FRAC_PI_2),
            axis_angle(&Vector3::new(0.48, -0.6, 0.64), 0.7),
        ];
        for f in &frames {
            for k in -400..=400 {
                let angle = k as f64 * 0.0123 + 1e-9 * (k % 7) as f64;
                let fast = about_z(f, angle);
                let general = f * axis_angle(&Vector3::z(), angle);
                for (a, b) in fast.iter().zip(general.iter()) {
                    assert!(a == b, "angle {angle}: {a:e} vs {b:e}");
                }
            }
        }
    }
}
