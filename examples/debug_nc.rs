use beamfix::config::Method;
use beamfix::evaluate::*;
fn main() {
    let layout = Layout::from_scenario("rhine", RHINE, 2).unwrap();
    let layout = Layout {
        positions_m: vec![layout.positions_m[1]],
        ..layout
    };
    let case = Case {
        sigma_s: 1e-4,
        motion: Motion::Turning,
        period_known: false,
        method: Method::Wls,
    };
    let s = run_case(&layout, &case, 60, 1);
    eprintln!(
        "fixes {} rms {:.3} crlb {:.3} nofix {}",
        s.fixes,
        s.rms_m(),
        s.crlb_m(),
        s.nofixes
    );
}
