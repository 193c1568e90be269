//! The `softctl` binary: a thin command-line layer over `softctl_cli`.

use anyhow::Result;
use clap::{Parser, Subcommand};
use softctl_cli::grub::{run_grub, GrubControl, GrubSetup};
use softctl_plant::units::rad_to_deg;

/// Control of pneumatic soft robots: closed-loop simulation of the Grub, King Louie
/// and the CARR ankle robot.
#[derive(Parser)]
#[command(name = "softctl", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// The built-in default run: the Grub (3 lb tip mass) tracking steps.
    Run {
        /// Seed of the sensor noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Where to write the MCAP log.
        #[arg(long, default_value = "runs/default.mcap")]
        out: std::path::PathBuf,
    },
    /// One Grub run with a chosen controller, payload and model inertia.
    Grub {
        /// The controller.
        #[arg(long, value_enum, default_value_t = Controller::Mpc)]
        controller: Controller,
        /// Tip payload of the simulated Grub, lb.
        #[arg(long, default_value_t = 3.0, allow_negative_numbers = true)]
        payload_lb: f64,
        /// Inertia of the controller's model, kg·m² (paper A: 0.1; Fig. 3: 0.01, 1).
        #[arg(long, default_value_t = 0.1, allow_negative_numbers = true)]
        model_inertia: f64,
        /// Seed of the sensor noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// MRAC adaptation gain Γ (all parameters).
        #[arg(long, allow_negative_numbers = true)]
        gamma: Option<f64>,
        /// MRAC leakage σ (all parameters).
        #[arg(long, allow_negative_numbers = true)]
        sigma: Option<f64>,
        /// MRAC reference-model rate α, 1/s.
        #[arg(long, allow_negative_numbers = true)]
        alpha: Option<f64>,
        /// Also run paper A's RLS inertia estimate, starting from this guess, kg·m².
        #[arg(long, allow_negative_numbers = true)]
        rls: Option<f64>,
        /// Where to write the MCAP log.
        #[arg(long, default_value = "runs/grub.mcap")]
        out: std::path::PathBuf,
    },
    /// Paper A's Table I on the simulated Grub: nominal MPC vs MRAC/MPC with 3 lb.
    Table1 {
        /// Seed of the sensor noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Paper B's Table 4 on the simulated CARR: PID, ILC, MPC single and dual over the
    /// five experiments of Table 3, next to the paper's values.
    Table4 {
        /// Where the MPCs' Eq 8 models come from.
        #[arg(long, value_enum, default_value_t = Models::Identified)]
        models: Models,
        /// Also run the paper's PID gains read literally and ILC with a retuned gain.
        #[arg(long)]
        extra: bool,
    },
    /// One King Louie run: links 2–4 under Coupling-Torque MPC tracking steps.
    KingLouie {
        /// The controller.
        #[arg(long, value_enum, default_value_t = ArmController::Nominal)]
        controller: ArmController,
        /// Payload in the gripper, lb (unknown to the controller).
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        payload_lb: f64,
        /// Seed of the sensor noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Where to write the MCAP log.
        #[arg(long, default_value = "runs/king_louie.mcap")]
        out: std::path::PathBuf,
    },
    /// Print the King Louie arm as URDF (for Foxglove, RViz and other tools).
    Urdf {
        /// Payload in the gripper, lb (0–3 in paper A).
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        payload_lb: f64,
    },
}

/// Controllers of the Grub.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum Controller {
    /// ISA PID on the chamber pressure difference.
    Pid,
    /// Nominal MPC.
    Mpc,
    /// MRAC/MPC, Ω in the prediction model (paper A Eq 7).
    MracMpc,
    /// MRAC with Ω subtracted from the MPC's input (Lavretsky, paper A Eq 12).
    MracInput,
}

impl From<Controller> for GrubControl {
    fn from(c: Controller) -> Self {
        use softctl_adapt::mrac::OmegaPath;
        match c {
            Controller::Pid => GrubControl::Pid,
            Controller::Mpc => GrubControl::Mpc,
            Controller::MracMpc => GrubControl::MracMpc(OmegaPath::PredictionModel),
            Controller::MracInput => GrubControl::MracMpc(OmegaPath::Input),
        }
    }
}

/// Sources of paper B's muscle models.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum Models {
    /// Identified by PSO on the simulated CARR (paper B's method).
    Identified,
    /// Table 2's values, identified on the hardware.
    Table2,
}

/// Controllers of King Louie.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum ArmController {
    /// Paper A's Coupling-Torque MPC (Eq 6), no payload in its model.
    PaperNominal,
    /// Coupling-Torque MPC with an offset-free acceleration-bias estimate.
    Nominal,
    /// MRAC/MPC, Ω in the prediction model (Eq 7) with the Eq 14 regressor.
    MracMpc,
}

fn print_grub(r: &softctl_cli::grub::GrubRun, path: &std::path::Path) {
    let psi = softctl_plant::units::PA_PER_PSI;
    println!(
        "{:>8} {:>10} {:>10} {:>10} {:>10}",
        "t_s", "goal_deg", "q_deg", "p+_psi", "p-_psi"
    );
    for k in (0..r.t.len()).step_by(20) {
        println!(
            "{:>8.1} {:>10.2} {:>10.2} {:>10.2} {:>10.2}",
            r.t[k],
            rad_to_deg(r.q_goal[k]),
            rad_to_deg(r.q[k]),
            r.u[k][0] / psi,
            r.u[k][1] / psi
        );
    }
    let m = r.metrics;
    println!(
        "steps {}: RMS error {:.2} deg, q_goal error {:.2} deg, 95% rise time {:.2} s, solver failures {}",
        m.steps,
        rad_to_deg(m.rms),
        rad_to_deg(m.goal_error),
        m.rise_time,
        r.solver_failures
    );
    if let Some(last) = r.inertia_estimate.last().filter(|e| e.is_finite()) {
        let settle = r
            .inertia_settling_time(0.05)
            .map_or("never".to_string(), |s| {
                format!("{s:.2} s after the first step")
            });
        println!(
            "RLS inertia: {last:.4} kg·m² at the end (truth {:.4}); within ±5 % from {settle}",
            r.true_inertia
        );
    }
    println!(
        "log: {} (open in Foxglove, or read with the mcap Python package)",
        path.display()
    );
}

/// Creates the log file (and its folders) before a run, so that a path that cannot be
/// written fails at once instead of after the simulation.
fn prepare_log(path: &std::path::Path) -> Result<()> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    }
    std::fs::File::create(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(())
}

fn main() -> std::process::ExitCode {
    match real_main() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("softctl: error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn real_main() -> Result<()> {
    let cli = Cli::parse();
    let default = Command::Run {
        seed: 1,
        out: "runs/default.mcap".into(),
    };
    match cli.command.unwrap_or(default) {
        Command::Run { seed, out } => {
            prepare_log(&out)?;
            let r = run_grub(&GrubSetup {
                seed,
                control: GrubControl::Mpc,
                ..GrubSetup::default()
            })?;
            let path = r.write_mcap(&out)?;
            println!(
                "Grub, 3 lb tip mass, {} (model I = 0.1 kg·m²)",
                r.controller
            );
            print_grub(&r, &path);
        }
        Command::Grub {
            controller,
            payload_lb,
            model_inertia,
            seed,
            gamma,
            sigma,
            alpha,
            rls,
            out,
        } => {
            prepare_log(&out)?;
            let base = GrubSetup::for_control(controller.into());
            let r = run_grub(&GrubSetup {
                seed,
                payload_kg: payload_lb * softctl_plant::units::KG_PER_LB,
                model_inertia,
                mrac_gamma: gamma.unwrap_or(base.mrac_gamma),
                mrac_sigma: sigma.unwrap_or(base.mrac_sigma),
                mrac_alpha: alpha.unwrap_or(base.mrac_alpha),
                rls_initial_inertia: rls,
                ..base
            })?;
            let path = r.write_mcap(&out)?;
            println!(
                "Grub, {payload_lb} lb tip mass, {} (model I = {model_inertia} kg·m²)",
                r.controller
            );
            print_grub(&r, &path);
        }
        Command::Table1 { seed } => {
            println!("Paper A Table I on the simulated Grub (3 lb), seed {seed}; paper's hardware values in brackets");
            println!(
                "{:<26} {:>18} {:>20} {:>18}",
                "controller", "RMS error deg", "q_goal error deg", "95% rise s"
            );
            let paper = [(17.22, 2.94, 6.29), (15.90, 2.10, 5.97)];
            let controls = [
                GrubControl::Mpc,
                GrubControl::MracMpc(softctl_adapt::mrac::OmegaPath::PredictionModel),
            ];
            for (control, (p_rms, p_goal, p_rise)) in controls.into_iter().zip(paper) {
                let r = run_grub(&GrubSetup {
                    seed,
                    control,
                    ..GrubSetup::default()
                })?;
                let m = r.metrics;
                println!(
                    "{:<26} {:>8.2} [{:>6.2}] {:>10.2} [{:>6.2}] {:>8.2} [{:>6.2}]",
                    r.controller,
                    rad_to_deg(m.rms),
                    p_rms,
                    rad_to_deg(m.goal_error),
                    p_goal,
                    m.rise_time,
                    p_rise
                );
            }
        }
        Command::Table4 { models, extra } => {
            use softctl_cli::carr::{table4, CarrControl, ModelSource, Table4Options};
            let mut options = Table4Options {
                models: match models {
                    Models::Identified => ModelSource::Identified,
                    Models::Table2 => ModelSource::Table2,
                },
                ..Table4Options::default()
            };
            if extra {
                options
                    .controllers
                    .extend([CarrControl::PidPaperGains, CarrControl::IlcRetuned]);
            }
            println!("{}", table4(&options)?.markdown());
        }
        Command::KingLouie {
            controller,
            payload_lb,
            seed,
            out,
        } => {
            use softctl_cli::king_louie::{run_king_louie, KingLouieControl, KingLouieSetup};
            prepare_log(&out)?;
            let base = match controller {
                ArmController::PaperNominal => KingLouieSetup::paper_nominal(),
                ArmController::Nominal => KingLouieSetup::default(),
                ArmController::MracMpc => KingLouieSetup {
                    control: KingLouieControl::MracMpc(
                        softctl_adapt::mrac::OmegaPath::PredictionModel,
                    ),
                    ..KingLouieSetup::paper_nominal()
                },
            };
            let r = run_king_louie(&KingLouieSetup {
                payload_kg: payload_lb * softctl_plant::units::KG_PER_LB,
                seed,
                ..base
            })?;
            let path = r.write_mcap(&out)?;
            println!("King Louie, {payload_lb} lb payload, links 2, 3, 4");
            println!("{}", r.summary());
            println!("log: {}", path.display());
        }
        Command::Urdf { payload_lb } => {
            if !payload_lb.is_finite() || payload_lb < 0.0 {
                anyhow::bail!("--payload-lb must be a finite mass ≥ 0, got {payload_lb}");
            }
            let mut arm = softctl_plant::king_louie::KingLouie::default();
            arm.set_payload(payload_lb * softctl_plant::units::KG_PER_LB);
            let mut text = String::new();
            arm.write_urdf(&mut text)?;
            print!("{text}");
        }
    }
    Ok(())
}
