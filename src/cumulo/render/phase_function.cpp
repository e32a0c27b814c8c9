/// @file phase_function.cpp
/// @brief Phase functions and their tables (see phase_function.h).
#include "cumulo/render/phase_function.h"
#include "cumulo/error.h"

#include <cmath>

namespace cumulo::render {

namespace {

/// Henyey–Greenstein × 4π.
double hg(double g, double c)
{
    const double d = 1.0 + g * g - 2.0 * g * c;
    return (1.0 - g * g) / (d * std::sqrt(d));
}

/// Draine's phase × 4π (Draine 2003, eq. 4): HG reshaped by (1 + α μ²).
double draine(double g, double alpha, double c)
{
    return hg(g, c) * (1.0 + alpha * c * c) / (1.0 + alpha * (1.0 + 2.0 * g * g) / 3.0);
}

std::string range_error(const std::string& where, const char* field, const char* range)
{
    return where + " " + field + " must be in " + range;
}

} // namespace

MieFit mie_fit(double d)
{
    if (!(d >= 5.0 && d <= 50.0))
        throw InputError("droplet_um " + std::to_string(d) +
                         " is outside [5, 50] (Jendersie & d'Eon's fit of Mie scattering)");
    // Jendersie & d'Eon 2023, eqs. for 5 <= d <= 50 µm (REFERENCES.md).
    return {std::exp(-0.0990567 / (d - 1.67154)), std::exp(-2.20679 / (d + 3.91029) - 0.428934),
            std::exp(3.62489 - 8.29288 / (d + 5.52825)), std::exp(-0.599085 / (d - 0.641583) - 0.665888)};
}

const char* to_string(PhaseKind k)
{
    switch (k) {
    case PhaseKind::Isotropic: return "isotropic";
    case PhaseKind::HG: return "hg";
    case PhaseKind::Dual: return "dual";
    case PhaseKind::Mie: return "mie";
    default: return "inherit";
    }
}

PhaseKind phase_kind(const std::string& s)
{
    if (s == "isotropic") return PhaseKind::Isotropic;
    if (s == "hg") return PhaseKind::HG;
    if (s == "dual") return PhaseKind::Dual;
    if (s == "mie") return PhaseKind::Mie;
    throw InputError("phase '" + s + "' (use isotropic, hg, dual or mie)");
}

void validate_phase_field(const std::string& field, double v, const std::string& where)
{
    if (field == "phase_g" || field == "phase_g2") {
        if (!(v > -1.0 && v < 1.0)) throw InputError(range_error(where, field.c_str(), "(-1, 1)"));
    } else if (field == "phase_w") {
        if (!(v >= 0.0 && v <= 1.0)) throw InputError(range_error(where, "phase_w", "[0, 1]"));
    } else if (field == "droplet_um") {
        if (!(v >= 5.0 && v <= 50.0))
            throw InputError(range_error(where, "droplet_um", "[5, 50] (the Mie fit's range)"));
    } else {
        throw InputError(where + " " + field + " is not a phase parameter");
    }
}

void validate_phase(const PhaseDesc& p, const std::string& where)
{
    if (p.kind == PhaseKind::Inherit) throw InputError(where + " phase is not set");
    validate_phase_field("phase_g", p.g, where);
    if (p.kind == PhaseKind::Dual) {
        validate_phase_field("phase_g2", p.g2, where);
        validate_phase_field("phase_w", p.w, where);
    }
    if (p.kind == PhaseKind::Mie) validate_phase_field("droplet_um", p.droplet_um, where);
}

bool is_isotropic(const PhaseDesc& p)
{
    return p.kind == PhaseKind::Isotropic || (p.kind == PhaseKind::HG && p.g * p.eccentricity == 0.0);
}

double phase_value(const PhaseDesc& p, double c)
{
    const double e = p.eccentricity;
    switch (p.kind) {
    case PhaseKind::HG: return hg(e * p.g, c);
    case PhaseKind::Dual: return (1.0 - p.w) * hg(e * p.g, c) + p.w * hg(e * p.g2, c);
    case PhaseKind::Mie: {
        const MieFit m = mie_fit(p.droplet_um);
        return (1.0 - m.w_d) * hg(e * m.g_hg, c) + m.w_d * draine(e * m.g_d, m.alpha, c);
    }
    default: return 1.0;
    }
}

std::vector<float> phase_table(const PhaseDesc& p, double angle_degrees)
{
    const int n = kPhaseTableSize;
    const double delta = 0.5 * angle_degrees * M_PI / 180.0;  // the disc's angular radius
    std::vector<float> table(n);
    for (int i = 0; i < n; ++i) {
        // s = sin(θ/2)^½  =>  cos θ = 1 − 2 s⁴
        const double s = double(i) / double(n - 1), s2 = s * s;
        const double c = 1.0 - 2.0 * s2 * s2;
        const double theta = 2.0 * std::asin(s2);
        if (delta <= 0.0 || (delta < 0.2 && theta > delta + 0.35)) {
            // Past 20° from a small disc every phase here is smooth on the
            // disc's scale: its average is its value (to ~δ²·p''/p < 1e-5).
            // A wide disc (an environment light's region) is averaged
            // everywhere.
            table[i] = float(phase_value(p, c));
            continue;
        }
        // The average over the disc of directions within δ of the light's
        // centre: cos γ = cos θ cos r + sin θ sin r cos φ, weight sin r.
        constexpr int kR = 32, kPhi = 32;
        const double st = std::sin(theta);
        double sum = 0.0, wsum = 0.0;
        for (int a = 0; a < kR; ++a) {
            const double r = delta * (double(a) + 0.5) / kR, wr = std::sin(r);
            const double cr = std::cos(r), sr = std::sin(r);
            for (int b = 0; b < kPhi; ++b) {
                const double phi = M_PI * (double(b) + 0.5) / kPhi;  // symmetric in φ
                double cg = c * cr + st * sr * std::cos(phi);
                cg = cg > 1.0 ? 1.0 : (cg < -1.0 ? -1.0 : cg);
                sum += wr * phase_value(p, cg);
                wsum += wr;
            }
        }
        table[i] = float(sum / wsum);
    }
    return table;
}

} // namespace cumulo::render
