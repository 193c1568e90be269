//! No input makes the scenario parser, the checks or the log reader panic: arbitrary
//! text, valid scenarios with one character changed, and real logs cut or corrupted
//! anywhere. Each either works or returns an error with a message.

use proptest::prelude::*;
use softctl_cli::scenario::ScenarioFile;

const BASE: &str = r#"robot = "grub"
seed = 3
duration_s = 1.0
[plant]
payload_lb = 1.5
[controller]
kind = "mrac-mpc"
[controller.mrac]
gamma = [1e-3, 1e-3, 0, 0, 0, 0]
[reference]
kind = "steps"
goals_deg = [0, 10]
hold_s = 0.5
"#;

fn parse_and_check(text: &str) {
    match ScenarioFile::parse(text, &[]) {
        Ok(f) => {
            if let Err(e) = softctl_cli::check(&f) {
                assert!(!e.to_string().is_empty());
            }
        }
        Err(e) => assert!(!e.to_string().is_empty()),
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_text_is_an_error_not_a_panic(text in ".{0,400}") {
        parse_and_check(&text);
    }

    #[test]
    fn a_scenario_with_one_character_changed_parses_or_names_its_error(
        at in 0usize..BASE.len(),
        c in prop::char::range(' ', '~'),
        delete in any::<bool>(),
    ) {
        let mut text: Vec<char> = BASE.chars().collect();
        let at = at.min(text.len() - 1);
        if delete {
            text.remove(at);
        } else {
            text[at] = c;
        }
        let text: String = text.into_iter().collect();
        parse_and_check(&text);
    }
}

/// A real log, once.
fn log_bytes() -> &'static [u8] {
    static BYTES: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    BYTES.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("softctl-prop-{}", std::process::id()));
        let file = ScenarioFile::parse(BASE, &[]).unwrap();
        let out = softctl_cli::run(
            &file,
            &softctl_cli::RunOptions {
                out_dir: Some(dir.clone()),
                no_log: false,
                live: None,
                keep_ticks: true,
            },
        )
        .unwrap();
        let bytes = std::fs::read(out.log.unwrap()).unwrap();
        std::fs::remove_dir_all(dir).unwrap();
        bytes
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 100, ..ProptestConfig::default() })]

    #[test]
    fn a_log_cut_or_corrupted_anywhere_reads_without_a_panic(
        cut in 0.0f64..1.0,
        flips in prop::collection::vec((0.0f64..1.0, any::<u8>()), 0..4),
    ) {
        let mut bytes = log_bytes().to_vec();
        bytes.truncate((cut * bytes.len() as f64) as usize);
        let n = bytes.len();
        for (at, b) in flips {
            if n > 0 {
                bytes[((at * n as f64) as usize).min(n - 1)] = b;
            }
        }
        let path = std::env::temp_dir().join(format!(
            "softctl-prop-log-{}-{:?}.mcap",
            std::process::id(),
            std::thread::current().id()
        ));
        std::fs::write(&path, &bytes).unwrap();
        let _ = softctl_cli::log::read_log(&path);
        let _ = softctl_cli::log::read_metadata(&path);
        let _ = softctl_cli::robots::review(&path);
        std::fs::remove_file(&path).unwrap();
    }
}
