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
    /// Print the King Louie arm as URDF (for Foxglove, RViz and other tools).
    Urdf {
        /// Payload in the gripper, lb (0–3 in paper A).
        #[arg(long, default_value_t = 0.0)]
        payload_lb: f64,
    },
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
            println!(
                "{:>8} {:>10} {:>10} {:>10} {:>10}",
                "t_s", "goal_deg", "q_deg", "p+_psi", "p-_psi"
            );
            let psi = softctl_plant::units::PA_PER_PSI;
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
                "steps {}: RMS error {:.2} deg, q_goal error {:.2} deg, 95% rise time {:.2} s",
                m.steps,
                rad_to_deg(m.rms),
                rad_to_deg(m.goal_error),
                m.rise_time
            );
            println!(
                "log: {} (open in Foxglove, or read with the mcap Python package)",
                path.display()
            );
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
