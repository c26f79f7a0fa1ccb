//! The gamap command line: `main` only sets up the process and dispatches (`cli`).

mod cli;

use std::process::ExitCode;

fn main() -> ExitCode {
    quiet_on_closed_stdout();
    match cli::run_command_line() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One sentence, the causes after it; the backtrace only when asked for.
            if std::env::var_os("RUST_BACKTRACE").is_some_and(|v| v != "0") {
                eprintln!("error: {e:?}");
            } else {
                eprintln!("error: {}", sentence(&e));
            }
            ExitCode::FAILURE
        }
    }
}

/// The error and the causes it does not already quote (many of gamap's sentences name their
/// cause, which `{:#}` would print a second time).
fn sentence(e: &anyhow::Error) -> String {
    let mut out = e.to_string();
    for cause in e.chain().skip(1) {
        let text = cause.to_string();
        if !out.contains(&text) {
            out.push_str(": ");
            out.push_str(&text);
        }
    }
    out
}

/// A reader that stopped reading (`gamap sim episodes | head`) ends the program quietly with
/// success, as for other command-line tools: `println!` panics on a closed stdout, and this
/// hook turns exactly that panic into an exit.
fn quiet_on_closed_stdout() {
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let message = info
            .payload()
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| info.payload().downcast_ref::<&str>().copied())
            .unwrap_or_default();
        if message.starts_with("failed printing to stdout")
            && message.to_ascii_lowercase().contains("broken pipe")
        {
            std::process::exit(0);
        }
        default_hook(info);
    }));
}
