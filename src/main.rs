//! `chango` command line: the offline design tools and the service. The
//! commands live in the library (`src/cli/`); see `chango::cli_main`.

fn main() {
    chango::cli_main();
}
