//! The tool subcommands in a sidecar built without the `tools` feature: each takes any
//! arguments and fails with a message naming the feature, so that `forewarn demo` on a lean
//! build says why instead of "unrecognized subcommand".

/// Any arguments (they are not looked at).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Ignored: this build has no tools.
    #[arg(trailing_var_arg = true, allow_hyphen_values = true, hide = true)]
    pub rest: Vec<String>,
}

fn refuse(name: &str) -> anyhow::Result<()> {
    anyhow::bail!(
        "`forewarn {name}` is one of the tools, and this binary was built without them \
         (cargo feature `tools`, e.g. `cargo build --no-default-features`); build with the default features to use it"
    )
}

macro_rules! stub {
    ($($module:ident => $name:literal),* $(,)?) => {$(
        #[doc = concat!("`forewarn ", $name, "`: not in this build.")]
        pub mod $module {
            pub use crate::cli::no_tools::Args;
            /// Fails: this build has no tools.
            pub fn run(_: Args) -> anyhow::Result<()> {
                crate::cli::no_tools::refuse($name)
            }
        }
    )*};
}

stub!(cell => "cell", demo => "demo", eval => "eval", fit => "fit", inspect_recording => "inspect-recording", latency => "latency");
