//! The experiment adapters of the built-in problems, one module each, and [`builtin`], the
//! registry the `mdh` binary and `cargo xtask` run.
//!
//! Adding a problem: its crate under `problems/` (a workspace member by the root's glob), a
//! module here with its `impl Problem` (about a hundred lines: the parameters' checks, the
//! hypotheses, the beliefs it supports, the trace labels), its line in `builtin_problems!` below
//! and its dependency line in this crate's `Cargo.toml`. The problem crate itself stays free of the experiment layer: it knows mdh-core
//! only, and the adapter is the one place that joins the two.

use mdh_experiment::{ConfigError, Registry};

/// Declares each built-in problem's adapter module, re-exports its adapter, and registers it in
/// [`builtin`]: one line per problem, `module: Adapter`.
macro_rules! builtin_problems {
    ($($module:ident: $adapter:ident),* $(,)?) => {
        $(
            mod $module;
            pub use $module::$adapter;
        )*

        #[doc = concat!("The built-in problems:", $(" `", stringify!($module), "`",)* ".")]
        pub fn builtin() -> Registry {
            Registry::new()$(.with($adapter))*
        }
    };
}

builtin_problems! {
    toy: ToyProblem,
    vdptrack: VdpTrackProblem,
    sda: SdaProblem,
}

/// A problem crate's parameter error under the config path `prefix`.
pub(crate) fn param_error(prefix: &str, e: mdh_core::Error) -> ConfigError {
    ConfigError::from_core(prefix, e)
}
