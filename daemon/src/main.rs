//! The `hrc-guard` binary: parses the command line and hands over to `hrc_guard::cli`.

fn main() -> std::process::ExitCode {
    hrc_guard::cli::main()
}
