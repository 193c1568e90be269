//! Global-best particle swarm optimisation (paper B Eq 9–10).
//!
//! ```text
//! V_i ← W V_i + C₁ r₁ ∘ (X_i,best − X_i) + C₂ r₂ ∘ (G_best − X_i)      (9)
//! X_i ← X_i + V_i                                                     (10)
//! ```
//!
//! `r₁, r₂` are drawn uniform in `[0, 1)` per particle and per dimension, every draw from
//! one seeded xoshiro256++ stream ([`softctl_plant::noise::Rng`]), so the same seed gives
//! the same swarm on every platform. The swarm minimises.
//!
//! # One iteration
//! [`Swarm::step`] evaluates the whole swarm once. The first step evaluates the initial
//! positions (uniform in the bounds); every later step first moves the particles by
//! Eq 9–10 and then evaluates. So `iterations` counts swarm evaluations and the budget is
//! exactly `N × iterations` fitness calls (paper B's 50 × 20 = 1000).
//!
//! # Bounds
//! A position component that leaves its interval is clamped onto the bound and that
//! velocity component is set to zero (an "absorbing wall": the particle stops there and
//! is pulled back by the attractors on later steps). An optional velocity clamp limits
//! `|V_d| ≤ v_max · (hi_d − lo_d)` before the move.
//!
//! # Parallel evaluation
//! With the `parallel` feature, `Swarm::step_parallel` evaluates the fitness over the
//! swarm with rayon. All random numbers are drawn serially before the evaluation and the
//! personal and global bests are reduced serially in particle order afterwards, so for a
//! pure fitness function the result is bit-identical to [`Swarm::step`].
//!
//! # Fitness values
//! A NaN fitness counts as `+∞`: it never becomes a best. Ties keep the earlier best.
//!
//! ```
//! use softctl_adapt::pso::{Bounds, PsoSettings, Swarm};
//! let sphere = |x: &[f64; 2]| x[0] * x[0] + x[1] * x[1];
//! let settings = PsoSettings { iterations: 100, ..PsoSettings::constriction() };
//! let bounds = Bounds::uniform(-5.0, 5.0);
//! let best = Swarm::<30, 2>::run(settings, bounds, sphere).unwrap();
//! assert!(best.fitness < 1e-8, "{best:?}");
//! ```

use crate::error::{require, AdaptError};
use softctl_plant::noise::Rng;

/// PSO settings. The defaults are paper B's.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PsoSettings {
    /// Inertia weight `W`. Default 0.9 (paper B).
    pub inertia: f64,
    /// Cognitive coefficient `C₁`. Default 2 (paper B).
    pub c1: f64,
    /// Social coefficient `C₂`. Default 2 (paper B).
    pub c2: f64,
    /// Swarm evaluations, the first at the initial positions. Default 20 (paper B).
    pub iterations: usize,
    /// Velocity clamp as a fraction of each dimension's range; `None` for no clamp.
    /// Default `None` (paper B mentions none).
    pub velocity_clamp: Option<f64>,
    /// Initial velocities are uniform in `±initial_velocity · (hi − lo)`. Default 0
    /// (assumed: paper B does not say; zero initial velocity is the usual recommendation,
    /// Engelbrecht, *Computational Intelligence*, 2007, §16.1).
    pub initial_velocity: f64,
    /// Seed of the random stream. Default 0 (assumed: any fixed value).
    pub seed: u64,
}

impl Default for PsoSettings {
    fn default() -> Self {
        PsoSettings {
            inertia: 0.9,
            c1: 2.0,
            c2: 2.0,
            iterations: 20,
            velocity_clamp: None,
            initial_velocity: 0.0,
            seed: 0,
        }
    }
}

impl PsoSettings {
    /// Clerc–Kennedy constriction coefficients (`W = 0.7298, C₁ = C₂ = 1.49618`; Clerc &
    /// Kennedy 2002), which converge where paper B's `W = 0.9, C = 2` (outside the
    /// second-order stability region `C₁ + C₂ < 24(1 − W²)/(7 − 5W)`) keeps exploring.
    /// Other fields are the defaults.
    pub fn constriction() -> Self {
        PsoSettings {
            inertia: 0.7298,
            c1: 1.49618,
            c2: 1.49618,
            ..PsoSettings::default()
        }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), AdaptError> {
        require(self.inertia.is_finite(), "inertia", "finite")?;
        require(
            self.c1.is_finite() && self.c1 >= 0.0,
            "c1",
            "finite and ≥ 0",
        )?;
        require(
            self.c2.is_finite() && self.c2 >= 0.0,
            "c2",
            "finite and ≥ 0",
        )?;
        require(self.iterations >= 1, "iterations", "≥ 1")?;
        if let Some(v) = self.velocity_clamp {
            require(v.is_finite() && v > 0.0, "velocity_clamp", "finite and > 0")?;
        }
        require(
            self.initial_velocity.is_finite() && self.initial_velocity >= 0.0,
            "initial_velocity",
            "finite and ≥ 0",
        )
    }
}

/// A box `lo ≤ x ≤ hi` per dimension.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds<const D: usize> {
    /// Lower bounds.
    pub lo: [f64; D],
    /// Upper bounds.
    pub hi: [f64; D],
}

impl<const D: usize> Bounds<D> {
    /// The same interval in every dimension.
    pub fn uniform(lo: f64, hi: f64) -> Self {
        Bounds {
            lo: [lo; D],
            hi: [hi; D],
        }
    }

    /// Checks `lo < hi`, both finite, in every dimension.
    pub fn validate(&self) -> Result<(), AdaptError> {
        require(D >= 1, "bounds", "at least one dimension")?;
        for d in 0..D {
            require(
                self.lo[d].is_finite() && self.hi[d].is_finite() && self.lo[d] < self.hi[d],
                "bounds",
                "finite with lo < hi in every dimension",
            )?;
        }
        Ok(())
    }
}

/// The best point a swarm has found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PsoResult<const D: usize> {
    /// The global best position.
    pub best: [f64; D],
    /// Its fitness.
    pub fitness: f64,
    /// Fitness evaluations spent.
    pub evaluations: usize,
    /// Swarm evaluations done.
    pub iterations: usize,
}

/// A swarm of `N` particles in `D` dimensions, all state inline (no heap):
/// `(4 N D + 2 N + D) · 8` bytes plus the generator — 50 × 6 is about 10 kB.
#[derive(Clone, Debug)]
pub struct Swarm<const N: usize, const D: usize> {
    settings: PsoSettings,
    bounds: Bounds<D>,
    rng: Rng,
    x: [[f64; D]; N],
    v: [[f64; D]; N],
    fit: [f64; N],
    pbest: [[f64; D]; N],
    pbest_fit: [f64; N],
    gbest: [f64; D],
    gbest_fit: f64,
    iteration: usize,
    /// Particles in use (`1 ≤ n ≤ N`).
    n: usize,
}

impl<const N: usize, const D: usize> Swarm<N, D> {
    /// A swarm of `N` particles at its random initial positions, not yet evaluated.
    pub fn new(settings: PsoSettings, bounds: Bounds<D>) -> Result<Self, AdaptError> {
        Self::with_particles(settings, bounds, N)
    }

    /// A swarm of `n ≤ N` particles (`N` is then a capacity): the same swarm, to the
    /// bit, as `Swarm<n, D>::new` (every random number is drawn per particle in use).
    pub fn with_particles(
        settings: PsoSettings,
        bounds: Bounds<D>,
        n: usize,
    ) -> Result<Self, AdaptError> {
        settings.validate()?;
        bounds.validate()?;
        require(
            n >= 1 && n <= N,
            "particles",
            "between 1 and the capacity N",
        )?;
        let mut rng = Rng::new(settings.seed);
        let mut x = [[0.0; D]; N];
        let mut v = [[0.0; D]; N];
        for i in 0..n {
            for d in 0..D {
                x[i][d] = rng.uniform_in(bounds.lo[d], bounds.hi[d]);
            }
            if settings.initial_velocity > 0.0 {
                for d in 0..D {
                    let r = settings.initial_velocity * (bounds.hi[d] - bounds.lo[d]);
                    v[i][d] = rng.uniform_in(-r, r);
                }
            }
        }
        Ok(Swarm {
            settings,
            bounds,
            rng,
            x,
            v,
            fit: [f64::INFINITY; N],
            pbest: x,
            pbest_fit: [f64::INFINITY; N],
            gbest: x[0],
            gbest_fit: f64::INFINITY,
            iteration: 0,
            n,
        })
    }

    /// The settings in force.
    pub fn settings(&self) -> &PsoSettings {
        &self.settings
    }

    /// Swarm evaluations done so far.
    pub fn iteration(&self) -> usize {
        self.iteration
    }

    /// Whether the configured number of iterations has been done.
    pub fn is_done(&self) -> bool {
        self.iteration >= self.settings.iterations
    }

    /// Particles in use.
    pub fn particles(&self) -> usize {
        self.n
    }

    /// Current positions, one per particle in use.
    pub fn positions(&self) -> &[[f64; D]] {
        &self.x[..self.n]
    }

    /// Fitness of the current positions (`+∞` before the first step).
    pub fn fitness(&self) -> &[f64] {
        &self.fit[..self.n]
    }

    /// The best so far (`fitness = +∞` before the first step).
    pub fn best(&self) -> PsoResult<D> {
        PsoResult {
            best: self.gbest,
            fitness: self.gbest_fit,
            evaluations: self.iteration * self.n,
            iterations: self.iteration,
        }
    }

    /// Eq 9–10 for every particle; all random numbers drawn here, in particle order.
    fn advance(&mut self) {
        let s = self.settings;
        for i in 0..self.n {
            for d in 0..D {
                let r1 = self.rng.uniform();
                let r2 = self.rng.uniform();
                let mut v = s.inertia * self.v[i][d]
                    + s.c1 * r1 * (self.pbest[i][d] - self.x[i][d])
                    + s.c2 * r2 * (self.gbest[d] - self.x[i][d]);
                if let Some(frac) = s.velocity_clamp {
                    let vmax = frac * (self.bounds.hi[d] - self.bounds.lo[d]);
                    v = v.clamp(-vmax, vmax);
                }
                let mut x = self.x[i][d] + v;
                if x < self.bounds.lo[d] {
                    x = self.bounds.lo[d];
                    v = 0.0;
                } else if x > self.bounds.hi[d] {
                    x = self.bounds.hi[d];
                    v = 0.0;
                }
                self.x[i][d] = x;
                self.v[i][d] = v;
            }
        }
    }

    /// Personal and global bests, reduced in particle order.
    fn update_bests(&mut self) {
        for i in 0..self.n {
            let f = if self.fit[i].is_nan() {
                f64::INFINITY
            } else {
                self.fit[i]
            };
            self.fit[i] = f;
            if f < self.pbest_fit[i] {
                self.pbest_fit[i] = f;
                self.pbest[i] = self.x[i];
            }
            if f < self.gbest_fit {
                self.gbest_fit = f;
                self.gbest = self.x[i];
            }
        }
        self.iteration += 1;
    }

    fn prepare(&mut self) {
        if self.iteration > 0 {
            self.advance();
        }
    }

    /// One swarm evaluation (see the module docs), fitness evaluated serially in particle
    /// order. Returns the best so far.
    pub fn step<F: FnMut(&[f64; D]) -> f64>(&mut self, mut fitness: F) -> PsoResult<D> {
        self.step_chunks(1, |xs, out| out[0] = fitness(&xs[0]))
    }

    /// [`Swarm::step`] with the fitness evaluated in parallel over the swarm (rayon);
    /// bit-identical to it for a pure fitness.
    #[cfg(feature = "parallel")]
    pub fn step_parallel<F: Fn(&[f64; D]) -> f64 + Sync>(&mut self, fitness: F) -> PsoResult<D> {
        self.step_chunks_parallel(1, |xs, out| out[0] = fitness(&xs[0]))
    }

    /// [`Swarm::step`] with the fitness evaluated `chunk` particles at a time:
    /// `fitness(xs, out)` fills `out[j]` with the fitness of `xs[j]` (`xs.len() ≤
    /// chunk`, shorter only for the last chunk), so that an evaluator can run several
    /// particles' work side by side. Bit-identical to [`Swarm::step`] when each
    /// `out[j]` is what the one-particle fitness gives for `xs[j]`.
    pub fn step_chunks<F: FnMut(&[[f64; D]], &mut [f64])>(
        &mut self,
        chunk: usize,
        mut fitness: F,
    ) -> PsoResult<D> {
        self.prepare();
        let (n, chunk) = (self.n, chunk.max(1));
        for (xs, out) in self.x[..n]
            .chunks(chunk)
            .zip(self.fit[..n].chunks_mut(chunk))
        {
            fitness(xs, out);
        }
        self.update_bests();
        self.best()
    }

    /// [`Swarm::step_chunks`] with the chunks evaluated in parallel (rayon); the same
    /// result.
    #[cfg(feature = "parallel")]
    pub fn step_chunks_parallel<F: Fn(&[[f64; D]], &mut [f64]) + Sync>(
        &mut self,
        chunk: usize,
        fitness: F,
    ) -> PsoResult<D> {
        use rayon::prelude::*;
        self.prepare();
        let (n, chunk) = (self.n, chunk.max(1));
        self.x[..n]
            .par_chunks(chunk)
            .zip(self.fit[..n].par_chunks_mut(chunk))
            .for_each(|(xs, out)| fitness(xs, out));
        self.update_bests();
        self.best()
    }

    /// Driver: a new swarm stepped until done.
    pub fn run<F: FnMut(&[f64; D]) -> f64>(
        settings: PsoSettings,
        bounds: Bounds<D>,
        mut fitness: F,
    ) -> Result<PsoResult<D>, AdaptError> {
        let mut swarm = Self::new(settings, bounds)?;
        while !swarm.is_done() {
            swarm.step(&mut fitness);
        }
        Ok(swarm.best())
    }

    /// Driver with parallel fitness evaluation; the same result as [`Swarm::run`].
    #[cfg(feature = "parallel")]
    pub fn run_parallel<F: Fn(&[f64; D]) -> f64 + Sync>(
        settings: PsoSettings,
        bounds: Bounds<D>,
        fitness: F,
    ) -> Result<PsoResult<D>, AdaptError> {
        let mut swarm = Self::new(settings, bounds)?;
        while !swarm.is_done() {
            swarm.step_parallel(&fitness);
        }
        Ok(swarm.best())
    }
}

/// Standard test functions with known minima, for tests and benchmarks.
pub mod test_functions {
    /// `Σ x²`; minimum 0 at the origin.
    pub fn sphere<const D: usize>(x: &[f64; D]) -> f64 {
        x.iter().map(|v| v * v).sum()
    }

    /// `Σ 100 (x_{i+1} − x_i²)² + (1 − x_i)²`; minimum 0 at `(1, …, 1)`.
    pub fn rosenbrock<const D: usize>(x: &[f64; D]) -> f64 {
        (0..D.saturating_sub(1))
            .map(|i| {
                let (a, b) = (x[i + 1] - x[i] * x[i], 1.0 - x[i]);
                100.0 * a * a + b * b
            })
            .sum()
    }

    /// `10 D + Σ (x² − 10 cos 2πx)`; minimum 0 at the origin, local minima at every
    /// integer point.
    pub fn rastrigin<const D: usize>(x: &[f64; D]) -> f64 {
        10.0 * D as f64
            + x.iter()
                .map(|v| v * v - 10.0 * libm::cos(2.0 * core::f64::consts::PI * v))
                .sum::<f64>()
    }
}

#[cfg(test)]
mod tests {
    use super::test_functions::*;
    use super::*;

    const SEEDS: [u64; 5] = [1, 2, 3, 4, 5];

    /// 30 particles in a swarm of capacity 64 are `Swarm<30, 3>` to the bit, every
    /// iteration, with random initial velocities and the clamp on (both draw numbers);
    /// 0 and 65 particles are refused.
    #[test]
    fn fewer_particles_in_a_larger_capacity_are_that_swarm() {
        let s = PsoSettings {
            iterations: 40,
            initial_velocity: 0.2,
            velocity_clamp: Some(0.3),
            seed: 9,
            ..PsoSettings::default()
        };
        let bounds = Bounds::uniform(-5.0, 5.0);
        let mut exact = Swarm::<30, 3>::new(s, bounds).unwrap();
        let mut big = Swarm::<64, 3>::with_particles(s, bounds, 30).unwrap();
        assert_eq!(big.particles(), 30);
        while !exact.is_done() {
            let a = exact.step(rastrigin);
            let b = big.step(rastrigin);
            assert_eq!(a, b);
            assert_eq!(exact.positions(), big.positions());
            assert_eq!(exact.fitness(), big.fitness());
        }
        assert!(big.is_done());
        for n in [0, 65] {
            assert!(Swarm::<64, 3>::with_particles(s, bounds, n).is_err());
        }
    }

    #[test]
    fn sphere_is_minimised_over_several_seeds() {
        for seed in SEEDS {
            let s = PsoSettings {
                iterations: 150,
                seed,
                ..PsoSettings::constriction()
            };
            let r = Swarm::<30, 3>::run(s, Bounds::uniform(-10.0, 10.0), sphere).unwrap();
            assert!(r.fitness < 1e-10, "seed {seed}: {r:?}");
            assert!(r.best.iter().all(|v| v.abs() < 1e-5));
            assert_eq!(r.evaluations, 4500);
        }
    }

    #[test]
    fn rosenbrock_is_minimised_over_several_seeds() {
        for seed in SEEDS {
            let s = PsoSettings {
                iterations: 300,
                seed,
                ..PsoSettings::constriction()
            };
            // Two dimensions: in three, a global-best swarm of this size often stalls in
            // the curved valley (f ≈ 1e-3 after 300 iterations).
            let r = Swarm::<40, 2>::run(s, Bounds::uniform(-5.0, 5.0), rosenbrock).unwrap();
            assert!(r.fitness < 1e-8, "seed {seed}: {r:?}");
            assert!(
                r.best.iter().all(|v| (v - 1.0).abs() < 1e-3),
                "seed {seed}: {r:?}"
            );
        }
    }

    #[test]
    fn rastrigin_global_minimum_is_found_over_several_seeds() {
        for seed in SEEDS {
            let s = PsoSettings {
                iterations: 200,
                seed,
                ..PsoSettings::constriction()
            };
            let r = Swarm::<50, 3>::run(s, Bounds::uniform(-5.12, 5.12), rastrigin).unwrap();
            // The nearest local minimum has f ≈ 1, so this asserts the global basin.
            assert!(r.fitness < 1e-8, "seed {seed}: {r:?}");
        }
    }

    #[test]
    fn papers_settings_with_bounds_reach_the_sphere_minimum_roughly() {
        // W = 0.9, C₁ = C₂ = 2, 50 × 20: the swarm keeps exploring, so only a coarse
        // tolerance holds.
        for seed in SEEDS {
            let s = PsoSettings {
                seed,
                ..PsoSettings::default()
            };
            let r = Swarm::<50, 3>::run(s, Bounds::uniform(-10.0, 10.0), sphere).unwrap();
            assert!(r.fitness < 1.0, "seed {seed}: {r:?}");
            assert_eq!(r.evaluations, 1000);
        }
    }

    #[test]
    fn positions_stay_in_bounds_and_velocity_clamp_holds() {
        let b = Bounds {
            lo: [-1.0, 0.0, 2.0],
            hi: [1.0, 5.0, 2.5],
        };
        let s = PsoSettings {
            velocity_clamp: Some(0.1),
            initial_velocity: 0.5,
            ..PsoSettings::default()
        };
        let mut sw = Swarm::<20, 3>::new(s, b).unwrap();
        let mut prev = sw.positions().to_vec();
        for _ in 0..20 {
            sw.step(|x: &[f64; 3]| -x[0] - x[1] + x[2]);
            for (i, x) in sw.positions().iter().enumerate() {
                for d in 0..3 {
                    assert!(x[d] >= b.lo[d] && x[d] <= b.hi[d]);
                    if sw.iteration() > 1 {
                        let step = (x[d] - prev[i][d]).abs();
                        assert!(step <= 0.1 * (b.hi[d] - b.lo[d]) + 1e-12);
                    }
                }
            }
            prev = sw.positions().to_vec();
        }
        // Linear objective: the optimum is the corner (1, 5, 2).
        let r = sw.best();
        assert!(
            r.best[0] > 0.9 && r.best[1] > 4.5 && r.best[2] < 2.05,
            "{r:?}"
        );
    }

    #[test]
    fn same_seed_same_result_other_seed_other_result() {
        let s = PsoSettings {
            seed: 11,
            ..PsoSettings::default()
        };
        let a = Swarm::<50, 3>::run(s, Bounds::uniform(-5.0, 5.0), rastrigin).unwrap();
        let b = Swarm::<50, 3>::run(s, Bounds::uniform(-5.0, 5.0), rastrigin).unwrap();
        assert_eq!(a.best.map(f64::to_bits), b.best.map(f64::to_bits));
        assert_eq!(a.fitness.to_bits(), b.fitness.to_bits());
        let c = Swarm::<50, 3>::run(
            PsoSettings { seed: 12, ..s },
            Bounds::uniform(-5.0, 5.0),
            rastrigin,
        )
        .unwrap();
        assert_ne!(a.best, c.best);
    }

    #[test]
    fn nan_fitness_never_becomes_the_best() {
        let f = |x: &[f64; 1]| if x[0] > 0.0 { f64::NAN } else { x[0] * x[0] };
        let r = Swarm::<10, 1>::run(PsoSettings::default(), Bounds::uniform(-1.0, 1.0), f).unwrap();
        assert!(r.fitness.is_finite() && r.best[0] <= 0.0);
    }

    #[cfg(feature = "parallel")]
    #[test]
    fn parallel_is_bit_identical_to_serial() {
        for seed in SEEDS {
            let s = PsoSettings {
                seed,
                iterations: 30,
                ..PsoSettings::default()
            };
            let b = Bounds::uniform(-5.12, 5.12);
            let mut a = Swarm::<50, 6>::new(s, b).unwrap();
            let mut p = a.clone();
            let (mut c, mut cp) = (a.clone(), a.clone());
            // Chunks of 3 (50 = 16 · 3 + 2: the last chunk is shorter).
            let chunked = |xs: &[[f64; 6]], out: &mut [f64]| {
                assert!(xs.len() <= 3 && xs.len() == out.len());
                for (x, f) in xs.iter().zip(out) {
                    *f = rastrigin(x);
                }
            };
            while !a.is_done() {
                a.step(rastrigin);
                p.step_parallel(rastrigin);
                c.step_chunks(3, chunked);
                cp.step_chunks_parallel(3, chunked);
                assert_eq!(c.fitness(), a.fitness());
                assert_eq!(cp.fitness(), a.fitness());
                assert_eq!(
                    a.positions()
                        .iter()
                        .map(|x| x.map(f64::to_bits))
                        .collect::<std::vec::Vec<_>>(),
                    p.positions()
                        .iter()
                        .map(|x| x.map(f64::to_bits))
                        .collect::<std::vec::Vec<_>>()
                );
            }
            let (ra, rp) = (a.best(), p.best());
            assert_eq!(ra.fitness.to_bits(), rp.fitness.to_bits());
            assert_eq!(ra.best.map(f64::to_bits), rp.best.map(f64::to_bits));
            assert_eq!(Swarm::<50, 6>::run_parallel(s, b, rastrigin).unwrap(), ra);
        }
    }

    #[test]
    fn settings_are_validated() {
        assert!(PsoSettings::default().validate().is_ok());
        let bad = PsoSettings {
            iterations: 0,
            ..PsoSettings::default()
        };
        assert!(Swarm::<5, 1>::new(bad, Bounds::uniform(0.0, 1.0)).is_err());
        assert!(Swarm::<5, 1>::new(PsoSettings::default(), Bounds::uniform(1.0, 1.0)).is_err());
    }
}
