//! Closed-form dynamics of a yaw joint carrying a planar chain: King Louie's shape.
//!
//! Joint 0 turns about the vertical; joints 1… turn about parallel horizontal axes at
//! right angles to it, so links 1… move in one vertical plane that turns with joint 0.
//! (Joints are counted from 0 here; the README and King Louie's docs count from 1.)
//! When every planar link's centre of mass lies on its own x axis (the line to the next
//! joint) and its inertia tensor is diagonal in its frame, the kinetic energy splits
//! (the split itself needs only the centre of mass in the plane and no products of
//! inertia with the pitch axis; the rest keeps the closed form short):
//!
//! ```text
//! T = ½ M₀₀(q) q̇₀² + ½ q̇ₚᵀ Mₚ(q) q̇ₚ,   M₀₀ = I₀ + Σᵢ (mᵢ rᵢ² + Aᵢ sin²φᵢ + Bᵢ cos²φᵢ)
//! ```
//!
//! with `I₀` link 0's inertia about the yaw axis, `φᵢ = q₁ + … + qᵢ` link `i`'s pitch,
//! `rᵢ` its centre of mass's radial coordinate (signed: the plane's horizontal axis),
//! `Aᵢ, Bᵢ` its inertia about its own x and y axes (the vertical is `(sin φ, cos φ, 0)`
//! in its frame) and `Mₚ` the planar chain's mass matrix, with the inertia `Cᵢ` about
//! the pitch axis. Lagrange's equations then read
//!
//! ```text
//! M₀₀ q̈₀ + q̇₀ Σⱼ ∂ⱼM₀₀ q̇ⱼ = τ₀
//! (Mₚ q̈ₚ)ⱼ + Σ_{i≥j} mᵢ Jᵢⱼ·aᵢ − ½ ∂ⱼM₀₀ q̇₀² + gⱼ = τⱼ                 (j ≥ 1)
//! ```
//!
//! where `Jᵢⱼ` is the planar Jacobian of centre of mass `i` for joint `j` (the vector
//! from joint `j` to it turned by 90°) and `aᵢ` its acceleration at `q̈ = 0`. Every sum
//! over `i ≥ j` is a composite of the links from `j` on (mass, first and second
//! moments), so one pass from the tip gives `M`, the velocity terms and gravity in
//! about 300 floating-point operations and three `sincos` for King Louie, where the
//! general [`SerialChain`] algorithms (Newton–Euler and the composite-body mass matrix
//! in 3-D) take about 2800. Both are the same equations of motion: the tests hold them
//! equal to rounding on random states and random chains of this shape.
//!
//! [`YawPlanarChain::from_chain`] recognises the shape (the zeros it relies on must be
//! zeros; rotations to 1e-15 of their entries) and returns `None` for any other chain,
//! which then keeps the general algorithms.

use crate::rigid_body::{solve_spd_decoupled, SerialChain};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// A yaw joint carrying a planar chain of `N − 1` pitch joints (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct YawPlanarChain<const N: usize> {
    /// Link 0's inertia about the yaw axis, kg·m².
    yaw_inertia: f64,
    /// Height of joint 1 above the base origin, m.
    height: f64,
    /// `length[i]`: from joint `i` to joint `i + 1` along link `i`'s x axis, m (0 for
    /// the last link and for link 0).
    length: [f64; N],
    /// Link masses, kg (entry 0 unused).
    mass: [f64; N],
    /// Centre of mass along the link's x axis, m (entry 0 unused).
    com: [f64; N],
    /// Inertia about the centre of mass: about the link's x axis (`A`), its y axis
    /// (`B`) and the pitch axis z (`C`), kg·m² (entry 0 unused).
    inertia: [[f64; 3]; N],
    /// Gravity's magnitude, straight down the yaw axis, m/s².
    gravity: f64,
}

impl<const N: usize> YawPlanarChain<N> {
    /// `chain` in closed form if it has the shape of the module docs: joint 0 about the
    /// base's z axis through the origin, gravity along it; joint 1 above the origin
    /// with its frame turned +90° about x (its z axis horizontal); every later joint
    /// on its parent's x axis, frame unturned; all joints about their own z; links 1…
    /// with their centre of mass on their x axis and a diagonal inertia tensor.
    /// `None` otherwise (or for `N < 2`).
    pub fn from_chain(chain: &SerialChain<N>) -> Option<Self> {
        if N < 2 {
            return None;
        }
        // Entry by entry, so that a NaN fails the test (`amax` would pass it over).
        let near = |a: &Matrix3<f64>, b: &Matrix3<f64>| {
            a.iter()
                .zip(b.iter())
                .all(|(x, y)| libm::fabs(x - y) <= 1e-15)
        };
        let pitch_frame = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0);
        let g = chain.gravity;
        let (j0, j1) = (chain.joints.first()?, chain.joints.get(1)?);
        let shape = g.x == 0.0
            && g.y == 0.0
            && g.z <= 0.0
            && chain.joints.iter().all(|j| j.axis == Vector3::z())
            && j0.origin == Vector3::zeros()
            && near(&j0.rotation, &Matrix3::identity())
            && j1.origin.x == 0.0
            && j1.origin.y == 0.0
            && near(&j1.rotation, &pitch_frame)
            && chain.joints.iter().skip(2).all(|j| {
                j.origin.y == 0.0 && j.origin.z == 0.0 && near(&j.rotation, &Matrix3::identity())
            })
            && chain.links.iter().skip(1).all(|l| {
                let i = &l.inertia;
                l.com.y == 0.0
                    && l.com.z == 0.0
                    && [
                        i[(0, 1)],
                        i[(0, 2)],
                        i[(1, 0)],
                        i[(1, 2)],
                        i[(2, 0)],
                        i[(2, 1)],
                    ]
                    .iter()
                    .all(|v| *v == 0.0)
            });
        if !shape {
            return None;
        }
        let l0 = chain.links.first()?;
        Some(YawPlanarChain {
            yaw_inertia: l0.inertia[(2, 2)] + l0.mass * (l0.com.x * l0.com.x + l0.com.y * l0.com.y),
            height: j1.origin.z,
            length: core::array::from_fn(|i| {
                if i >= 1 && i + 1 < N {
                    chain.joints[i + 1].origin.x
                } else {
                    0.0
                }
            }),
            mass: core::array::from_fn(|i| chain.links[i].mass),
            com: core::array::from_fn(|i| chain.links[i].com.x),
            inertia: core::array::from_fn(|i| {
                let t = &chain.links[i].inertia;
                [t[(0, 0)], t[(1, 1)], t[(2, 2)]]
            }),
            gravity: -g.z,
        })
    }

    /// Each planar link's place at `q` (index 0 unused): its joint's and centre of
    /// mass's coordinates `(r, h)` in the plane, and its pitch's sine and cosine.
    fn places(&self, q: &SVector<f64, N>) -> Places<N> {
        let mut phi = 0.0;
        let mut joint = [0.0, self.height];
        let mut out = Places {
            joint: [[0.0; 2]; N],
            com: [[0.0; 2]; N],
            sin_cos: [(0.0, 0.0); N],
        };
        for i in 1..N {
            phi += q[i];
            let (s, c) = libm::sincos(phi);
            out.joint[i] = joint;
            out.com[i] = [joint[0] + self.com[i] * c, joint[1] + self.com[i] * s];
            out.sin_cos[i] = (s, c);
            joint = [joint[0] + self.length[i] * c, joint[1] + self.length[i] * s];
        }
        out
    }

    /// The mass matrix `M(q)` and the bias `C(q, q̇) q̇ + g(q)` (the torques that give
    /// `q̈ = 0`), in one pass.
    pub fn terms(
        &self,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
    ) -> (SMatrix<f64, N, N>, SVector<f64, N>) {
        let places = self.places(q);
        // Outward: each centre of mass's acceleration at q̈ = 0 (the centripetal terms
        // of the links before it and its own).
        let mut rate = 0.0;
        let mut joint_acc = [0.0, 0.0];
        let mut acc = [[0.0; 2]; N];
        for i in 1..N {
            rate += qd[i];
            let (s, c) = places.sin_cos[i];
            let w2 = rate * rate;
            acc[i] = [
                joint_acc[0] - self.com[i] * w2 * c,
                joint_acc[1] - self.com[i] * w2 * s,
            ];
            joint_acc = [
                joint_acc[0] - self.length[i] * w2 * c,
                joint_acc[1] - self.length[i] * w2 * s,
            ];
        }
        // Inward: composites of links k.. and, from them, row k of the planar block,
        // joint k's velocity and gravity torques and ∂M₀₀/∂q_k.
        let mut mass_matrix = SMatrix::<f64, N, N>::zeros();
        let mut bias = SVector::<f64, N>::zeros();
        let mut m00 = self.yaw_inertia;
        let mut m00_dot = 0.0; // Σ_k ∂M₀₀/∂q_k q̇_k
        let (mut m, mut first, mut second) = (0.0, [0.0; 2], 0.0);
        let (mut pitch_inertia, mut rh, mut tilt) = (0.0, 0.0, 0.0);
        let (mut force, mut torque) = ([0.0; 2], 0.0); // Σ m a, Σ m p × a
        for k in (1..N).rev() {
            let (mk, p, a) = (self.mass[k], places.com[k], acc[k]);
            let [ia, ib, ic] = self.inertia[k];
            let (s, c) = places.sin_cos[k];
            m += mk;
            first = [first[0] + mk * p[0], first[1] + mk * p[1]];
            second += mk * (p[0] * p[0] + p[1] * p[1]);
            pitch_inertia += ic;
            rh += mk * p[0] * p[1];
            tilt += (ia - ib) * s * c;
            force = [force[0] + mk * a[0], force[1] + mk * a[1]];
            torque += mk * cross(&p, &a);
            m00 += mk * p[0] * p[0] + ia * s * s + ib * c * c;
            let ok = places.joint[k];
            // M_jk = Σ_{i≥k} m_i (p_i − o_j)·(p_i − o_k) + Σ_{i≥k} C_i for j ≤ k.
            for j in 1..=k {
                let oj = places.joint[j];
                let v = second - (oj[0] + ok[0]) * first[0] - (oj[1] + ok[1]) * first[1]
                    + (oj[0] * ok[0] + oj[1] * ok[1]) * m
                    + pitch_inertia;
                mass_matrix[(j, k)] = v;
                mass_matrix[(k, j)] = v;
            }
            // ∂M₀₀/∂q_k = −2 Σ m_i r_i (h_i − h_ok) + 2 Σ (A_i − B_i) sin φ_i cos φ_i.
            let dm00 = 2.0 * (tilt - (rh - ok[1] * first[0]));
            m00_dot += dm00 * qd[k];
            bias[k] = torque - cross(&ok, &force) - 0.5 * dm00 * qd[0] * qd[0]
                + self.gravity * (first[0] - m * ok[0]);
        }
        mass_matrix[(0, 0)] = m00;
        bias[0] = qd[0] * m00_dot;
        (mass_matrix, bias)
    }

    /// The partial derivatives `∂M/∂q_i` for every joint `i`, exactly. Nothing depends
    /// on the yaw. `∂M₀₀/∂q_i` is the composite sum of [`Self::terms`]. Turning pitch
    /// joint `i` turns every point beyond it about joint `i`'s place `o_i`
    /// (`δx = (x − o_i)` turned by 90°), so with `a = max(j, k)`, `b = min(j, k)` and
    /// `Σ_{l≥x} m_l (p_l − u) × (p_l − v) = (v − u) × h_x + m_x u × v` (2-D cross
    /// products, `m_x`, `h_x` the mass and first moment of links `x..`), the planar
    /// entry `M_jk` has the derivative 0 for `i ≤ b` (all of it turns together),
    /// `Σ_{l≥a} m_l [(p_l − o_i) × (p_l − o_a) + (p_l − o_a) × (p_l − o_b)]` for
    /// `b < i ≤ a`, and `Σ_{l≥i} m_l [(p_l − o_i) × (p_l − o_j) + (p_l − o_i) × (p_l − o_k)]`
    /// for `i > a`; the links' own inertias about the pitch axis do not change.
    pub fn mass_matrix_partials(&self, q: &SVector<f64, N>) -> [SMatrix<f64, N, N>; N] {
        let places = self.places(q);
        // The composites of links x.. (mass, first moment) and ∂M₀₀/∂q_x, from the tip.
        let mut mass = [0.0; N];
        let mut first_moment = [[0.0; 2]; N];
        let mut dm00 = [0.0; N];
        let (mut m, mut first, mut rh, mut tilt) = (0.0, [0.0; 2], 0.0, 0.0);
        for k in (1..N).rev() {
            let (mk, p) = (self.mass[k], places.com[k]);
            let [ia, ib, _] = self.inertia[k];
            let (s, c) = places.sin_cos[k];
            m += mk;
            first = [first[0] + mk * p[0], first[1] + mk * p[1]];
            rh += mk * p[0] * p[1];
            tilt += (ia - ib) * s * c;
            mass[k] = m;
            first_moment[k] = first;
            dm00[k] = 2.0 * (tilt - (rh - places.joint[k][1] * first[0]));
        }
        // Σ_{l≥x} m_l (p_l − u) × (p_l − v).
        let pair = |x: usize, u: &[f64; 2], v: &[f64; 2]| {
            cross(&[v[0] - u[0], v[1] - u[1]], &first_moment[x]) + mass[x] * cross(u, v)
        };
        let mut dm = [SMatrix::<f64, N, N>::zeros(); N];
        for (i, di) in dm.iter_mut().enumerate().skip(1) {
            di[(0, 0)] = dm00[i];
            let oi = places.joint[i];
            for a in 1..N {
                for b in 1..=a {
                    let (oa, ob) = (places.joint[a], places.joint[b]);
                    let v = if i <= b {
                        0.0
                    } else if i <= a {
                        pair(a, &oi, &oa) + pair(a, &oa, &ob)
                    } else {
                        pair(i, &oi, &oa) + pair(i, &oi, &ob)
                    };
                    di[(a, b)] = v;
                    di[(b, a)] = v;
                }
            }
        }
        dm
    }

    /// Forward dynamics `q̈ = M⁻¹ (τ − C q̇ − g)`; `None` if `M` is not positive
    /// definite (a malformed chain).
    pub fn forward_dynamics(
        &self,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        tau: &SVector<f64, N>,
    ) -> Option<SVector<f64, N>> {
        let (mass_matrix, bias) = self.terms(q, qd);
        // M is block diagonal (M₀ⱼ = 0): the yaw is solved alone.
        solve_spd_decoupled::<N, 1>(&mass_matrix, &(tau - bias))
    }
}

/// A planar chain's places at one configuration (see [`YawPlanarChain::places`]).
struct Places<const N: usize> {
    joint: [[f64; 2]; N],
    com: [[f64; 2]; N],
    sin_cos: [(f64, f64); N],
}

/// The 2-D cross product `a × b` in the plane's `(r, h)` coordinates.
fn cross(a: &[f64; 2], b: &[f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::king_louie::KingLouieParams;
    use crate::rigid_body::{axis_angle, christoffel, JointFrame, LinkInertia};

    fn next(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }

    /// The largest entry of `a − b` over `scale`; infinite if either holds a NaN (so a
    /// NaN can never pass as agreement).
    fn gap<const R: usize, const C: usize>(
        a: &SMatrix<f64, R, C>,
        b: &SMatrix<f64, R, C>,
        scale: f64,
    ) -> f64 {
        a.iter().zip(b.iter()).fold(0.0, |w, (x, y)| {
            let d = libm::fabs(x - y) / scale;
            if d.is_nan() {
                f64::INFINITY
            } else {
                w.max(d)
            }
        })
    }

    /// King Louie with `payload` kg at the gripper, as the plant merges it.
    fn arm(payload: f64) -> SerialChain<4> {
        let p = KingLouieParams::default();
        let mut chain = p.chain;
        chain.links[3] = chain.links[3].with_point_mass(payload, &p.end_effector);
        chain
    }

    /// A random chain of this shape with `N` joints: link 0 with its centre of mass off
    /// the yaw axis and a full inertia tensor, signed lengths and centres of mass, one
    /// massless planar link when `N > 2`.
    fn random_chain<const N: usize>(seed: &mut u64) -> SerialChain<N> {
        let mut pos = |lo: f64, hi: f64| lo + (hi - lo) * (next(seed) + 0.5);
        let joints = core::array::from_fn(|i| JointFrame {
            origin: match i {
                0 => Vector3::zeros(),
                1 => Vector3::new(0.0, 0.0, pos(-0.2, 0.3)),
                _ => Vector3::new(pos(-0.4, 0.4), 0.0, 0.0),
            },
            rotation: if i == 1 {
                axis_angle(&Vector3::x(), core::f64::consts::FRAC_PI_2)
            } else {
                Matrix3::identity()
            },
            axis: Vector3::z(),
        });
        let links = core::array::from_fn(|i| {
            if i == 0 {
                let g = Matrix3::from_fn(|_, _| pos(-0.1, 0.1));
                LinkInertia {
                    mass: pos(0.1, 1.0),
                    com: Vector3::new(pos(-0.1, 0.1), pos(-0.1, 0.1), pos(0.0, 0.1)),
                    inertia: g * g.transpose() + Matrix3::identity() * 0.01,
                }
            } else {
                let mass = if i == 2 { 0.0 } else { pos(0.05, 1.5) };
                LinkInertia {
                    mass,
                    com: Vector3::new(pos(-0.2, 0.3), 0.0, 0.0),
                    inertia: Matrix3::from_diagonal(&Vector3::new(
                        pos(1e-4, 0.02),
                        pos(1e-4, 0.02),
                        pos(1e-4, 0.02),
                    )),
                }
            }
        });
        SerialChain {
            joints,
            links,
            gravity: Vector3::new(0.0, 0.0, -pos(0.0, 12.0)),
        }
    }

    /// `M`, the bias, `q̈` and `∂M/∂q` (and with them the Christoffel `C`) of the closed
    /// form against the general algorithms on `chain` at random states (both signs of
    /// every angle and rate, beyond any joint range); the largest relative gap of each.
    fn worst_gaps<const N: usize>(
        chain: &SerialChain<N>,
        seed: &mut u64,
        trials: usize,
    ) -> [f64; 4] {
        let fast = YawPlanarChain::from_chain(chain).expect("the shape");
        let mut worst = [0.0f64; 4];
        for _ in 0..trials {
            let q = SVector::<f64, N>::from_fn(|_, _| 6.0 * next(seed));
            let qd = SVector::<f64, N>::from_fn(|_, _| 8.0 * next(seed));
            let tau = SVector::<f64, N>::from_fn(|_, _| 20.0 * next(seed));
            let (mass, bias) = fast.terms(&q, &qd);
            let want_m = chain.mass_matrix(&q);
            let want_bias = chain.inverse_dynamics(&q, &qd, &SVector::zeros(), true);
            let want_qdd = chain.forward_dynamics(&q, &qd, &tau).unwrap();
            let qdd = fast.forward_dynamics(&q, &qd, &tau).unwrap();
            worst[0] = worst[0].max(gap(&mass, &want_m, want_m.amax()));
            worst[1] = worst[1].max(gap(&bias, &want_bias, want_bias.amax().max(1.0)));
            worst[2] = worst[2].max(gap(&qdd, &want_qdd, want_qdd.amax().max(1.0)));
            let (dm, want) = (
                fast.mass_matrix_partials(&q),
                chain.mass_matrix_partials(&q),
            );
            let scale = want.iter().map(|d| d.amax()).fold(1e-9, f64::max);
            for (d, w) in dm.iter().zip(&want) {
                worst[3] = worst[3].max(gap(d, w, scale));
            }
            let c = christoffel(&dm, &qd);
            let want_c = chain.coriolis_matrix(&q, &qd);
            worst[3] = worst[3].max(gap(&c, &want_c, want_c.amax().max(1e-3)));
        }
        worst
    }

    /// King Louie at payloads 0 to 3 lb: the closed form's `M`, bias, `q̈` and `∂M/∂q`
    /// equal Newton–Euler's, the composite-body algorithm's and the exact partials to
    /// rounding. (Checked by hand that each of three mutations fails it: the sign of
    /// the yaw's centrifugal term, of the inertia difference `A − B`, of one term of
    /// the partials' middle case.)
    #[test]
    fn the_closed_form_is_the_general_chains_dynamics() {
        let mut seed = 7;
        for k in 0..5 {
            let w = worst_gaps(&arm(1.36 * k as f64 / 4.0), &mut seed, 100);
            assert!(
                w[0] < 1e-13 && w[1] < 1e-13 && w[2] < 1e-12 && w[3] < 1e-13,
                "{w:?}"
            );
        }
    }

    /// The same on random chains of the shape with 2, 3 and 5 joints.
    #[test]
    fn random_chains_of_the_shape_agree_too() {
        let mut seed = 3;
        for _ in 0..20 {
            let w2 = worst_gaps(&random_chain::<2>(&mut seed), &mut seed, 10);
            let w3 = worst_gaps(&random_chain::<3>(&mut seed), &mut seed, 10);
            let w5 = worst_gaps(&random_chain::<5>(&mut seed), &mut seed, 10);
            for w in [w2, w3, w5] {
                assert!(
                    w[0] < 1e-12 && w[1] < 1e-12 && w[2] < 1e-10 && w[3] < 1e-12,
                    "{w:?}"
                );
            }
        }
    }

    /// Only the shape is taken in closed form: anything it relies on, changed, keeps the
    /// general algorithms (and the closed form would be wrong for each: the general
    /// chain's accelerations differ).
    #[test]
    fn any_other_chain_is_refused() {
        let base = arm(0.5);
        assert!(YawPlanarChain::from_chain(&base).is_some());
        type Change = fn(&mut SerialChain<4>);
        let variants: [(&str, Change); 12] = [
            ("centre of mass off the plane", |c| c.links[2].com.z = 0.01),
            ("centre of mass off the link's axis", |c| {
                c.links[2].com.y = 0.01
            }),
            ("product of inertia with the pitch axis", |c| {
                c.links[3].inertia[(0, 2)] = 1e-4;
                c.links[3].inertia[(2, 0)] = 1e-4;
            }),
            ("product of inertia in the plane", |c| {
                c.links[1].inertia[(0, 1)] = 1e-3;
                c.links[1].inertia[(1, 0)] = 1e-3;
            }),
            ("tilted joint", |c| {
                c.joints[2].rotation = axis_angle(&Vector3::x(), 0.1)
            }),
            ("joint 1 turned the other way", |c| {
                c.joints[1].rotation = axis_angle(&Vector3::x(), -core::f64::consts::FRAC_PI_2)
            }),
            ("an axis along −z", |c| c.joints[3].axis = -Vector3::z()),
            ("a joint off its parent's x axis", |c| {
                c.joints[3].origin.z = 0.02
            }),
            ("sideways gravity", |c| {
                c.gravity = Vector3::new(0.5, 0.0, -9.8)
            }),
            ("gravity upwards", |c| {
                c.gravity = Vector3::new(0.0, 0.0, 9.8)
            }),
            ("joint 1 off the yaw axis", |c| c.joints[1].origin.y = 0.02),
            ("a NaN in a rotation", |c| {
                c.joints[2].rotation[(0, 1)] = f64::NAN
            }),
        ];
        let q = SVector::<f64, 4>::new(0.3, 0.5, -0.4, 0.7);
        let fast = YawPlanarChain::from_chain(&base).unwrap();
        let a = fast.forward_dynamics(&q, &q, &q).unwrap();
        for (name, change) in variants {
            let mut chain = base;
            change(&mut chain);
            assert!(YawPlanarChain::from_chain(&chain).is_none(), "{name}");
            if let Some(b) = chain.forward_dynamics(&q, &q, &q) {
                assert!((a - b).amax() > 1e-6, "{name}: {a} {b}");
            }
        }
        // A chain of one joint has no plane.
        let one = SerialChain::<1> {
            joints: [base.joints[0]],
            links: [LinkInertia::cylinder_x(1.0, 0.1, 0.3, Vector3::zeros())],
            gravity: base.gravity,
        };
        assert!(YawPlanarChain::from_chain(&one).is_none());
    }
}
