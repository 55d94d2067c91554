fn main() {
    // The FMI logger callback is variadic; stable Rust cannot define a variadic function,
    // so it is written in C and hands the formatted text back to Rust.
    cc::Build::new()
        .file("src/logger.c")
        .compile("fmi_host_logger");
    println!("cargo:rerun-if-changed=src/logger.c");
}
