//! Port data of the Stage 4 subgraph: the types and codecs are `ras-types`' (one definition,
//! shared with external plugins), re-exported here; this module adds only what ties them to the
//! backends.

pub use ras_types::align::*;

/// The matches a backend found, as port data.
pub fn matches_from_backend(m: &[Vec<ras_backends::PixelMatch>]) -> ViewMatches {
    ViewMatches(
        m.iter()
            .map(|v| v.iter().map(|p| (p.a, p.b, p.score)).collect())
            .collect(),
    )
}

/// The matches of view `i`, as the backends' type.
pub fn view_matches(m: &ViewMatches, i: usize) -> Vec<ras_backends::PixelMatch> {
    m.0[i]
        .iter()
        .map(|&(a, b, score)| ras_backends::PixelMatch { a, b, score })
        .collect()
}
