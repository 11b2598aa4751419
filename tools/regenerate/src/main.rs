//! `cargo run -p mpc-regenerate`: rewrites every expansion under `generated/src` and prints
//! what each cost (expansion time, lines).

fn main() -> std::process::ExitCode {
    let mut failed = false;
    println!("| instance file | expansion time | emitted lines |");
    println!("| --- | --- | --- |");
    for spec in mpc_regenerate::specs() {
        match mpc_regenerate::expansion(&spec) {
            Ok(e) => {
                let path = mpc_regenerate::expansion_path(&e.module);
                if let Err(err) = std::fs::write(&path, &e.text) {
                    eprintln!("{}: {err}", path.display());
                    failed = true;
                }
                println!(
                    "| {} | {:.1} ms | {} |",
                    e.module,
                    e.expand_time.as_secs_f64() * 1e3,
                    e.lines
                );
            }
            Err(err) => {
                eprintln!("{}: {err}", spec.display());
                failed = true;
            }
        }
    }
    if failed {
        std::process::ExitCode::FAILURE
    } else {
        std::process::ExitCode::SUCCESS
    }
}
