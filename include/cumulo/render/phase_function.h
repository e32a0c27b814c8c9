/// @file phase_function.h
/// @brief The phase functions a render offers (a render setting, overridable
///        per light) and the tables the kernels read (kernels/phase.h).
///
/// All are normalised to ∫ p dω = 1 and returned × 4π (isotropic = 1):
/// - Henyey–Greenstein: p = (1 − g²) / (4π (1 + g² − 2g cos θ)^{3/2});
/// - dual lobe: (1 − w)·HG(g) + w·HG(g2) (clouds: g 0.8, g2 −0.3…−0.5,
///   w 0.2–0.5);
/// - Mie, approximately (Jendersie & d'Eon 2023): (1 − w_D)·HG(g_HG) +
///   w_D·Draine(g_D, α), Draine(μ; g, α) = HG(μ; g)·(1 + αμ²)/(1 + α(1 +
///   2g²)/3), with g_HG, g_D, α, w_D fitted functions of the droplet
///   diameter d for 5 ≤ d ≤ 50 µm (REFERENCES.md, mie_fit).
///
/// A distant light has an angular diameter (the sun's 0.53°): its table is
/// the phase averaged over that disc, which is what turns Mie's forward
/// spike (g_HG ≈ 0.995) into a bright silver lining instead of fireflies.
#pragma once
#include "cumulo/render/kernels/phase.h"

#include <string>
#include <vector>

namespace cumulo::render {

struct PhaseDesc {
    PhaseKind kind = PhaseKind::HG;
    double g = 0.0;            ///< HG g; the dual lobe's first (forward) lobe
    double g2 = -0.4;          ///< dual: the second (backward) lobe
    double w = 0.3;            ///< dual: the second lobe's weight
    double droplet_um = 20.0;  ///< Mie: droplet diameter, µm
    /// Every lobe's g scaled by this (a multiple-scattering octave's c^i).
    double eccentricity = 1.0;
};

/// Jendersie & d'Eon's fit for droplet diameter d (µm).
struct MieFit {
    double g_hg, g_d, alpha, w_d;
};

/// @throw InputError d outside [5, 50] µm (the fit's range)
MieFit mie_fit(double droplet_um);

/// "isotropic", "hg", "dual", "mie" (and "inherit").
const char* to_string(PhaseKind k);
/// @throw InputError an unknown name (the message lists the names)
PhaseKind phase_kind(const std::string& name);

/// Refuses g, g2 outside (−1, 1), w outside [0, 1], a droplet size outside
/// the fit's range, Inherit: an InputError naming @a where and the field
/// (e.g. "render setting phase_g2 must be in (-1, 1)").
void validate_phase(const PhaseDesc& p, const std::string& where);

/// The range check of one phase parameter by its setting's name (phase_g,
/// phase_g2: (−1, 1); phase_w: [0, 1]; droplet_um: [5, 50]), the one
/// validate_phase and a light's own fields use.
/// @throw InputError "<where> <field> must be in <range>"
void validate_phase_field(const std::string& field, double value, const std::string& where);

/// True when the phase is exactly isotropic (isotropic, or HG with g = 0):
/// the kernels then skip it.
bool is_isotropic(const PhaseDesc& p);

/// p(θ)·4π.
double phase_value(const PhaseDesc& p, double cos_theta);

/// The kernels' table (kernels/phase.h, kPhaseTableSize entries) of @a p,
/// averaged over a light's disc of angular diameter @a angle_degrees (0: a
/// point in the sky, or a local light).
std::vector<float> phase_table(const PhaseDesc& p, double angle_degrees = 0.0);

} // namespace cumulo::render
