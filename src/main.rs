fn main() -> std::process::ExitCode {
    scizor_convert::cli::main()
}
