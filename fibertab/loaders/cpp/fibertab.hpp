// fibertab.hpp: load fibertab tables in C++ and look values up in them (header only, C++17).
//
// The C++ twin of the Python loader (fibertab.load, Table.eval_angles) and of docs/FORMAT.md,
// which it follows to the letter: it opens a single-part scanline OpenEXR file, checks every
// rule of FORMAT.md §10 with the same messages, unfolds folded axes (§8), and looks values up
// multilinearly in the axes' own samples, clamping outside them (§9), in double precision.
// Factored tables (§13, format version 2) load through the same Table::load and answer the same
// lookups from their factors D and Ĝ (class FactoredTable, closed-form index maps, §13.4).
//
// Needs OpenEXR's C++ library (3.x; Debian: libopenexr-dev) and nlohmann's JSON header
// (Debian: nlohmann-json3-dev):
//
//     g++ -std=c++17 -O2 my_renderer.cpp $(pkg-config --cflags --libs OpenEXR)
//
//     #include "fibertab.hpp"
//     fibertab::Table t = fibertab::Table::load("silk.exr");      // throws fibertab::Error
//     std::array<double, 2> ds = t.lookup(theta_l, phi_l, theta_v, phi_e, H);   // diffuse, specular
//     std::array<double, 2> ds = t.lookup_topology(theta_l, phi_l, theta_v, phi_e, H_math, b);
//     std::array<double, 2> ds = t.eval(L, V, H);                // L, V unit vectors in (T, B, N)
//
// Errors: fibertab::Error, whose kind() names the Python class of the same refusal
// ("TableFileError", "ForeignFileError", "CorruptFileError", "FormatVersionError") or
// "ParameterError" for a lookup that the table cannot answer (FORMAT.md §9).

#pragma once

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputPart.h>
#include <ImfMultiPartInputFile.h>
#include <ImfPartType.h>
#include <ImfStringAttribute.h>
#include <ImfStringVectorAttribute.h>
#include <nlohmann/json.hpp>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace fibertab {

using json = nlohmann::json;

// --- constants of FORMAT.md -------------------------------------------------------------------

inline constexpr int FORMAT_VERSION = 1;
inline constexpr int FACTORED_FORMAT_VERSION = 2;  // §13: factored tables (dense ones may carry it too)
inline constexpr std::size_t MAX_JSON_BYTES = std::size_t(16) << 20;  // §5
inline constexpr int MAX_JSON_DEPTH = 16;
inline constexpr std::uint64_t MAX_CELLS = std::uint64_t(1) << 34;  // stored cells, §5
inline constexpr std::size_t MIN_AXIS_SAMPLES = 2;
inline constexpr std::size_t MAX_AXIS_SAMPLES = std::size_t(1) << 16;
inline constexpr std::uint64_t MAX_LOAD_CELLS = std::uint64_t(1) << 28;  // unfolded cells, R47
inline constexpr double SYMMETRY_ATOL = 1e-12;                           // §8
inline constexpr double FIXED_HEIGHT_ATOL = 1e-6;                        // §9
inline const double SQRT3 = std::sqrt(3.0);
inline const std::array<const char*, 5> CANONICAL_ORDER = {"theta_l", "phi_l", "theta_v", "phi_e", "H"};
inline const std::array<const char*, 5> STORAGE_ORDER = {"H", "theta_l", "theta_v", "phi_l", "phi_e"};
inline const std::array<const char*, 3> ROW_AXES = {"H", "theta_l", "theta_v"};

class Error : public std::runtime_error {
public:
    Error(std::string kind, const std::string& message) : std::runtime_error(message), kind_(std::move(kind)) {}
    const std::string& kind() const noexcept { return kind_; }

private:
    std::string kind_;
};

struct Axis {
    std::string name;
    std::vector<double> samples;  // strictly increasing
    std::string sampling;
    std::array<double, 2> domain{};
    bool folded = false;
    std::size_t count() const { return samples.size(); }
};

namespace detail {

inline std::string quoted(const std::string& path) { return "'" + path + "'"; }

[[noreturn]] inline void corrupt(const std::string& where, const std::string& what) {
    throw Error("CorruptFileError", where + ": " + what);
}

inline void need(bool ok, const std::string& where, const std::string& what) {
    if (!ok) corrupt(where, what);
}

inline std::string shown(const json& v) {  // a JSON value in a message
    std::string s = v.dump(-1, ' ', false, json::error_handler_t::replace);
    return s.substr(0, 80);
}

inline std::string joined(const std::vector<std::string>& names, const char* sep = ", ") {
    std::string out;
    for (std::size_t i = 0; i < names.size(); ++i) out += (i ? sep : "") + names[i];
    return out;
}

// Strict UTF-8 (no overlong forms, no surrogates, nothing above U+10FFFF), as Python decodes it.
inline bool valid_utf8(const std::string& s) {
    const auto* p = reinterpret_cast<const unsigned char*>(s.data());
    std::size_t n = s.size(), i = 0;
    while (i < n) {
        unsigned c = p[i];
        std::size_t len;
        unsigned lo = 0x80, hi = 0xBF;
        if (c < 0x80) { ++i; continue; }
        if (c >= 0xC2 && c <= 0xDF) len = 2;
        else if (c >= 0xE0 && c <= 0xEF) { len = 3; if (c == 0xE0) lo = 0xA0; if (c == 0xED) hi = 0x9F; }
        else if (c >= 0xF0 && c <= 0xF4) { len = 4; if (c == 0xF0) lo = 0x90; if (c == 0xF4) hi = 0x8F; }
        else return false;
        if (i + len > n) return false;
        if (p[i + 1] < lo || p[i + 1] > hi) return false;
        for (std::size_t k = 2; k < len; ++k)
            if (p[i + k] < 0x80 || p[i + k] > 0xBF) return false;
        i += len;
    }
    return true;
}

// The nesting depth of a JSON text (brackets outside strings), stopping past the limit.
inline int depth(const std::string& text) {
    int d = 0, best = 0;
    bool in_str = false, esc = false;
    for (char ch : text) {
        if (in_str) {
            if (esc) esc = false;
            else if (ch == '\\') esc = true;
            else if (ch == '"') in_str = false;
        } else if (ch == '"') {
            in_str = true;
        } else if (ch == '[' || ch == '{') {
            best = std::max(best, ++d);
            if (best > MAX_JSON_DEPTH) return best;
        } else if (ch == ']' || ch == '}') {
            --d;
        }
    }
    return best;
}

// A product of sample counts (at most 2^80) as decimal text, and whether it exceeds ``limit``.
inline std::pair<std::string, bool> product(const std::vector<std::size_t>& counts, std::uint64_t limit) {
    std::vector<unsigned> digits = {1};  // little-endian decimal digits: exact, no 128-bit integer
    long double approx = 1;
    for (std::size_t c : counts) {
        unsigned long long carry = 0;
        for (unsigned& d : digits) {
            unsigned long long v = (unsigned long long)d * c + carry;
            d = unsigned(v % 10);
            carry = v / 10;
        }
        for (; carry; carry /= 10) digits.push_back(unsigned(carry % 10));
        approx *= (long double)c;
    }
    std::string s;
    for (std::size_t i = digits.size(); i-- > 0;) s += char('0' + digits[i]);
    return {s, approx > (long double)limit};
}

inline int canonical_index(const std::string& name) {
    for (int k = 0; k < 5; ++k)
        if (name == CANONICAL_ORDER[k]) return k;
    return -1;
}

inline const char* partner_of(const std::string& folded) {
    return folded == "phi_l" ? "phi_e" : "theta_v";
}

// One axis object (R23–R30).
inline Axis check_axis(const json& obj, const std::string& where) {
    need(obj.is_object() && obj.contains("name") && obj.contains("samples"), where, "an axis lacks its name or samples");
    const json& jname = obj["name"];
    need(jname.is_string() && canonical_index(jname.get<std::string>()) >= 0, where, "unknown axis " + shown(jname));
    Axis a;
    a.name = jname.get<std::string>();
    if (obj.contains("folded")) {
        need(obj["folded"].is_boolean(), where, "axis " + a.name + ": 'folded' must be true or false");
        a.folded = obj["folded"].get<bool>();
    }
    const json& s = obj["samples"];
    std::size_t least = a.folded ? 1 : MIN_AXIS_SAMPLES;
    bool ok = s.is_array() && s.size() >= least && s.size() <= MAX_AXIS_SAMPLES;
    if (ok)
        for (const json& v : s) ok = ok && v.is_number();
    need(ok, where, "axis " + a.name + ": 'samples' must list " + std::to_string(MIN_AXIS_SAMPLES) + " to " +
                    std::to_string(MAX_AXIS_SAMPLES) + " numbers (a folded axis 1 to " +
                    std::to_string(MAX_AXIS_SAMPLES) + ")");
    need(obj.contains("count") && obj["count"].is_number_integer() && obj["count"] == json(s.size()), where,
         "axis " + a.name + ": count does not match its samples");
    need(obj.contains("sampling") && obj["sampling"].is_string(), where, "axis " + a.name + ": 'sampling' must be a string");
    const json* dom = obj.contains("domain") ? &obj["domain"] : nullptr;
    need(dom && dom->is_array() && dom->size() == 2 && (*dom)[0].is_number() && (*dom)[1].is_number(), where,
         "axis " + a.name + ": 'domain' must be two numbers");
    a.sampling = obj["sampling"].get<std::string>();
    a.domain = {(*dom)[0].get<double>(), (*dom)[1].get<double>()};
    for (const json& v : s) a.samples.push_back(v.get<double>());
    for (std::size_t i = 1; i < a.samples.size(); ++i)
        need(a.samples[i] > a.samples[i - 1], where, "axis " + a.name + ": samples must increase");
    return a;
}

inline std::vector<Axis> check_factored(const json& doc, const std::string& where);

// The document (R14–R43): the axes it describes, in canonical order, stored (folded) counts.
inline std::vector<Axis> check(const json& doc, const std::string& where) {
    need(doc.is_object(), where, "the fibertab document is not a JSON object");
    json format = doc.contains("format") ? doc["format"] : json();
    need(format == "fibertab", where, "the document's format is " + shown(format) + ", not \"fibertab\"");
    need(doc.contains("format_version") && doc["format_version"].is_number_integer(), where,
         "format_version is missing or not an integer");
    const json& version = doc["format_version"];
    if (version != json(FORMAT_VERSION) && version != json(FACTORED_FORMAT_VERSION)) {
        bool newer = version.is_number_unsigned() ? version.get<std::uint64_t>() > std::uint64_t(FACTORED_FORMAT_VERSION)
                                                  : version.get<std::int64_t>() > FACTORED_FORMAT_VERSION;
        throw Error("FormatVersionError", where + ": fibertab format version " + version.dump() +
                                              ", but this fibertab reads versions " + std::to_string(FORMAT_VERSION) +
                                              " to " + std::to_string(FACTORED_FORMAT_VERSION) + " only" +
                                              (newer ? "; upgrade fibertab" : ""));
    }
    if (version == json(FACTORED_FORMAT_VERSION) && doc.contains("kind")) {  // §13.2: absent means dense
        const json& kind = doc["kind"];
        need(kind == "dense" || kind == "factored", where, "kind must be \"dense\" or \"factored\"; got " + shown(kind));
        if (kind == "factored") return check_factored(doc, where);
    }
    for (const char* key : {"model", "quantity", "pixel_type", "axes", "layout", "channels", "symmetry"})
        need(doc.contains(key), where, std::string("the document has no '") + key + "'");
    const json& model = doc["model"];
    need(model.is_object() && model.contains("name") && model["name"].is_string() && model.contains("parameters") &&
             model["parameters"].is_object(),
         where, "'model' must be an object with a string 'name' and an object 'parameters'");
    const json& q = doc["quantity"];
    need(q == "intensity" || q == "brdf", where, "quantity must be \"intensity\" or \"brdf\"; got " + shown(q));
    const json& pt = doc["pixel_type"];
    need(pt == "float32" || pt == "float16", where, "pixel_type must be \"float32\" or \"float16\"; got " + shown(pt));
    const json& jaxes = doc["axes"];
    need(jaxes.is_array() && jaxes.size() >= 4 && jaxes.size() <= 5, where, "'axes' must list 4 or 5 axes");
    std::vector<Axis> axes;
    for (const json& obj : jaxes) axes.push_back(check_axis(obj, where));
    std::vector<std::string> names;
    for (const Axis& a : axes) names.push_back(a.name);
    bool ordered = true;
    for (std::size_t i = 1; i < axes.size(); ++i)
        ordered = ordered && canonical_index(names[i]) > canonical_index(names[i - 1]);
    for (int k = 0; k < 4; ++k)
        ordered = ordered && std::find(names.begin(), names.end(), CANONICAL_ORDER[k]) != names.end();
    need(ordered, where, "axes must be theta_l, phi_l, theta_v, phi_e [, H] in that order; got " + joined(names));
    std::vector<std::size_t> counts;
    for (const Axis& a : axes) counts.push_back(a.count());
    const auto [cells, too_many] = product(counts, MAX_CELLS);
    need(!too_many, where, "the axes describe " + cells + " cells, more than the " + std::to_string(MAX_CELLS) +
                               " allowed");
    bool five = axes.size() == 5;
    if (doc.contains("fixed")) {
        const json& fixed = doc["fixed"];
        need(fixed.is_object(), where, "'fixed' must be an object");
        if (fixed.contains("H")) {
            const json& h = fixed["H"];
            need(!five && h.is_number() && h.get<double>() >= 0.0 && h.get<double>() <= SQRT3, where,
                 "fixed H must be a number in [0, √3], in a table without an H axis");
        }
    }
    const json& lay = doc["layout"];
    need(lay.is_object() && lay.contains("width") && lay["width"].is_number_integer() && lay.contains("height") &&
             lay["height"].is_number_integer(),
         where, "the layout lacks its width and height");
    auto count_of = [&](const char* name) -> std::uint64_t {
        for (const Axis& a : axes)
            if (a.name == name) return a.count();
        return 0;
    };
    std::vector<std::string> order, rows;
    for (const char* n : STORAGE_ORDER)
        if (count_of(n)) order.push_back(n);
    for (const char* n : ROW_AXES)
        if (count_of(n)) rows.push_back(n);
    need(lay.contains("storage_order") && lay["storage_order"] == json(order), where,
         "the layout's storage_order must be " + joined(order));
    const std::vector<std::string> columns = {"phi_l", "phi_e"};
    need(lay.contains("rows") && lay["rows"] == json(rows) && lay.contains("columns") && lay["columns"] == json(columns),
         where, "the layout's rows/columns must be " + joined(rows) + " / " + joined(columns));
    std::uint64_t height = 1;
    for (const std::string& r : rows) height *= count_of(r.c_str());
    need(lay["width"] == json(count_of("phi_l") * count_of("phi_e")) && lay["height"] == json(height), where,
         "the layout's width x height does not match the axes' sample counts");
    const json& ch = doc["channels"];
    bool chans = ch.is_array() && ch.size() == 2;
    const char* want[2] = {"diffuse", "specular"};
    for (std::size_t i = 0; chans && i < 2; ++i)
        chans = ch[i].is_object() && ch[i].contains("name") && ch[i]["name"] == want[i];
    need(chans, where, "channels must be 'diffuse' and 'specular'");
    const json& sym = doc["symmetry"];
    json folded = sym.is_object() ? (sym.contains("folded") ? sym["folded"] : json::array()) : json();
    bool fold_ok = folded.is_array();
    for (std::size_t i = 0; fold_ok && i < folded.size(); ++i)
        fold_ok = folded[i] == "phi_l" || folded[i] == "theta_l";
    need(fold_ok, where, "symmetry.folded must list folded axes among phi_l, theta_l");
    for (const Axis& a : axes) {
        bool listed = std::find(folded.begin(), folded.end(), json(a.name)) != folded.end();
        need(a.folded == listed, where, "axis " + a.name + ": its 'folded' flag disagrees with 'symmetry'");
        if (!a.folded) continue;
        for (double v : a.samples) need(v > 0.0, where, "folded axis " + a.name + " must hold positive samples only");
        const char* partner = partner_of(a.name);
        const Axis& p = axes[std::find(names.begin(), names.end(), partner) - names.begin()];
        std::size_t m = p.count();
        for (std::size_t j = 0; j < m; ++j)
            need(std::fabs(p.samples[j] + p.samples[m - 1 - j]) <= SYMMETRY_ATOL, where,
                 "a table folded in " + a.name + " needs " + partner + " samples symmetric about 0");
    }
    return axes;
}

inline std::optional<std::uint64_t> memory_bytes() {
    long pages = sysconf(_SC_PHYS_PAGES), size = sysconf(_SC_PAGE_SIZE);
    if (pages <= 0 || size <= 0) return std::nullopt;
    return std::uint64_t(pages) * std::uint64_t(size);
}

inline std::string gib(double bytes) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.1f", bytes / double(std::uint64_t(1) << 30));
    return buf;
}

inline const char* type_name(Imf::PixelType t) {
    switch (t) {
        case Imf::UINT: return "uint32";
        case Imf::HALF: return "float16";
        case Imf::FLOAT: return "float32";
        default: return "unknown";
    }
}

// --- factored tables (FORMAT.md §13) ----------------------------------------------------------

inline constexpr double HALF_PI = 1.5707963267948966;
inline constexpr double BRDF_THETA_EDGE = HALF_PI - 1e-3;  // §13.1: a brdf lookup's clamp of θ_L
inline const std::array<const char*, 5> WARP_NAMES = {"cell_centres", "inset_nodes", "nodes", "chebyshev", "sqrt_nodes"};

// Whether a version-2 document is a factored table (§13.2; a version-1 document is dense).
inline bool is_factored(const json& doc) {
    return doc.is_object() && doc.contains("format_version") && doc["format_version"] == json(2) &&
           doc.contains("kind") && doc["kind"] == "factored";
}

// The warp w(x) of a factored axis' sampling (§13.3), its argument clamped into its domain.
inline double warp(const std::string& sampling, double x) {
    if (sampling == "chebyshev") return std::acos(std::min(std::max(-x / HALF_PI, -1.0), 1.0));
    if (sampling == "sqrt_nodes") return std::sqrt(std::max(x, 0.0));
    return x;
}

inline const char* warp_formula(const std::string& sampling) {
    if (sampling == "chebyshev") return "acos(-2x/pi)";
    if (sampling == "sqrt_nodes") return "sqrt(x)";
    return "x";
}

// Whether the samples are equally spaced in their warp, to 1e-9 of its range (F18).
inline bool evenly_warped(const Axis& a, double rtol = 1e-9) {
    const std::size_t n = a.count();
    if (n < 2) return false;
    std::vector<double> w(n);
    for (std::size_t i = 0; i < n; ++i) w[i] = warp(a.sampling, a.samples[i]);
    const double step = (w[n - 1] - w[0]) / double(n - 1);
    if (!(step > 0.0)) return false;
    const double tol = rtol * std::max(1.0, std::fabs(w[n - 1]));
    for (std::size_t i = 0; i < n; ++i)
        if (!(std::fabs(w[i] - (w[0] + step * double(i))) <= tol)) return false;
    return true;
}

inline bool factor_number(const json& obj, const char* key) {
    return obj.is_object() && obj.contains(key) && obj[key].is_number() && std::isfinite(obj[key].get<double>()) &&
           obj[key].get<double>() >= 0.0;
}

// One axis object of a factored document (F7–F18).
inline Axis check_factored_axis(const json& obj, const std::string& where) {
    need(obj.is_object() && obj.contains("name") && obj.contains("samples"), where, "an axis lacks its name or samples");
    const json& jname = obj["name"];
    const bool known = jname == "phi_l" || jname == "phi_e" || jname == "H" || jname == "r";
    need(jname.is_string() && known, where, "unknown axis " + shown(jname));
    Axis a;
    a.name = jname.get<std::string>();
    const json& s = obj["samples"];
    bool ok = s.is_array() && s.size() >= MIN_AXIS_SAMPLES && s.size() <= MAX_AXIS_SAMPLES;
    if (ok)
        for (const json& v : s) ok = ok && v.is_number();
    need(ok, where, "axis " + a.name + ": 'samples' must list " + std::to_string(MIN_AXIS_SAMPLES) + " to " +
                    std::to_string(MAX_AXIS_SAMPLES) + " numbers");
    need(obj.contains("count") && obj["count"].is_number_integer() && obj["count"] == json(s.size()), where,
         "axis " + a.name + ": count does not match its samples");
    need(!obj.contains("folded") || obj["folded"] == json(false), where,
         "axis " + a.name + ": a factored table folds no axis");
    const json sampling = obj.contains("sampling") ? obj["sampling"] : json();
    bool known_sampling = false;
    for (const char* w : WARP_NAMES) known_sampling = known_sampling || sampling == w;
    std::vector<std::string> warps(WARP_NAMES.begin(), WARP_NAMES.end());
    need(sampling.is_string() && known_sampling, where,
         "axis " + a.name + ": a factored table's sampling must be one of " + joined(warps) + "; got " + shown(sampling));
    const json* dom = obj.contains("domain") ? &obj["domain"] : nullptr;
    need(dom && dom->is_array() && dom->size() == 2 && (*dom)[0].is_number() && (*dom)[1].is_number(), where,
         "axis " + a.name + ": 'domain' must be two numbers");
    a.sampling = sampling.get<std::string>();
    a.domain = {(*dom)[0].get<double>(), (*dom)[1].get<double>()};
    for (const json& v : s) a.samples.push_back(v.get<double>());
    for (std::size_t i = 1; i < a.samples.size(); ++i)
        need(a.samples[i] > a.samples[i - 1], where, "axis " + a.name + ": samples must increase");
    if (a.name == "r") {
        need(a.samples.front() >= 0.0, where, "axis r: samples must be ≥ 0");
    } else if (a.name == "H") {
        need(a.samples.front() >= 0.0 && a.samples.back() <= SQRT3 + 1e-12, where, "axis H: samples must lie in [0, √3]");
    } else {
        bool inside = true;
        for (double v : a.samples) inside = inside && std::fabs(v) < HALF_PI;
        need(inside, where, "axis " + a.name + ": samples must lie in (−π/2, π/2)");
    }
    need(evenly_warped(a), where, "axis " + a.name + ": its samples are not equally spaced in its sampling's index map " +
                                      warp_formula(a.sampling));
    return a;
}

// A factored document (FORMAT.md §13.6, F2–F27; format, version and kind are checked): its axes
// in the order phi_l, phi_e[, H], r.
inline std::vector<Axis> check_factored(const json& doc, const std::string& where) {
    for (const char* key : {"model", "quantity", "pixel_type", "axes", "factors", "layout", "channels"})
        need(doc.contains(key), where, std::string("the document has no '") + key + "'");
    const json& model = doc["model"];
    need(model.is_object() && model.contains("name") && model["name"].is_string() && model.contains("parameters") &&
             model["parameters"].is_object(),
         where, "'model' must be an object with a string 'name' and an object 'parameters'");
    const json& q = doc["quantity"];
    need(q == "intensity" || q == "brdf", where, "quantity must be \"intensity\" or \"brdf\"; got " + shown(q));
    const json& pt = doc["pixel_type"];
    need(pt == "float32" || pt == "float16", where, "pixel_type must be \"float32\" or \"float16\"; got " + shown(pt));
    const json& jaxes = doc["axes"];
    need(jaxes.is_array() && jaxes.size() >= 3 && jaxes.size() <= 4, where, "a factored table's 'axes' must list 3 or 4 axes");
    std::vector<Axis> axes;
    for (const json& obj : jaxes) axes.push_back(check_factored_axis(obj, where));
    std::vector<std::string> names;
    for (const Axis& a : axes) names.push_back(a.name);
    const bool five = names == std::vector<std::string>{"phi_l", "phi_e", "H", "r"};
    need(five || names == std::vector<std::string>{"phi_l", "phi_e", "r"}, where,
         "a factored table's axes must be phi_l, phi_e [, H], r in that order; got " + joined(names));
    const std::size_t n_h = five ? axes[2].count() : 1, planes = 1 + axes.back().count();
    const auto [values, too_many] = product({n_h, axes[0].count(), axes[1].count(), planes}, MAX_CELLS);
    need(!too_many, where, "the axes describe " + values + " values, more than the " + std::to_string(MAX_CELLS) +
                               " allowed");
    if (doc.contains("fixed")) {
        const json& fixed = doc["fixed"];
        need(fixed.is_object(), where, "'fixed' must be an object");
        if (fixed.contains("H")) {
            const json& h = fixed["H"];
            need(!five && h.is_number() && h.get<double>() >= 0.0 && h.get<double>() <= SQRT3, where,
                 "fixed H must be a number in [0, √3], in a table without an H axis");
        }
    }
    const json& fac = doc["factors"];
    const bool fac_ok = fac.is_object() && fac.contains("diffuse") && fac.contains("specular") &&
                        factor_number(fac["diffuse"], "cos_theta_l_power") &&
                        factor_number(fac["specular"], "cos_theta_l_power") &&
                        factor_number(fac["specular"], "exponent") && factor_number(fac["specular"], "kappa");
    need(fac_ok, where, "'factors' must give diffuse.cos_theta_l_power and specular.exponent, "
                        "specular.cos_theta_l_power and specular.kappa as numbers ≥ 0");
    const json& lay = doc["layout"];
    need(lay.is_object() && lay.contains("width") && lay["width"].is_number_integer() && lay.contains("height") &&
             lay["height"].is_number_integer(),
         where, "the layout lacks its width and height");
    const std::vector<std::string> order = five ? std::vector<std::string>{"H", "phi_l", "plane", "phi_e"}
                                                : std::vector<std::string>{"phi_l", "plane", "phi_e"};
    const std::vector<std::string> rows = five ? std::vector<std::string>{"H", "phi_l"} : std::vector<std::string>{"phi_l"};
    const std::vector<std::string> columns = {"plane", "phi_e"};
    need(lay.contains("storage_order") && lay["storage_order"] == json(order) && lay.contains("rows") &&
             lay["rows"] == json(rows) && lay.contains("columns") && lay["columns"] == json(columns),
         where, "the layout must have storage_order " + joined(order) + ", rows " + joined(rows) + " and columns " +
                    joined(columns));
    need(lay.contains("planes") && lay["planes"] == json(planes) && lay["width"] == json(planes * axes[1].count()) &&
             lay["height"] == json(n_h * axes[0].count()),
         where, "the layout's planes, width x height do not match the axes' sample counts");
    const json& ch = doc["channels"];
    need(ch.is_array() && ch.size() == 1 && ch[0].is_object() && ch[0].contains("name") && ch[0]["name"] == "factors",
         where, "a factored table's channels must be 'factors'");
    return axes;
}

}  // namespace detail

// A factored table in memory (FORMAT.md §13): D and Ĝ on the axes (phi_l, phi_e[, H], r), and the
// lookup of §13.4, in double precision and in the order of the Python loader's FactoredTable.
// Table::load returns a Table that holds one of these for a factored file; its lookup, eval and
// lookup_topology answer from it, so callers need not know the kind.
class FactoredTable {
public:
    // The image (rows (H, phi_l), columns (plane, phi_e), §13.5) of a checked document.
    FactoredTable(const json& meta, std::vector<Axis> axes, const std::vector<float>& image)
        : axes_(std::move(axes)) {
        const json& fac = meta["factors"];
        power_d_ = fac["diffuse"]["cos_theta_l_power"].get<double>();
        power_s_ = fac["specular"]["cos_theta_l_power"].get<double>();
        exponent_ = fac["specular"]["exponent"].get<double>();
        kappa_ = fac["specular"]["kappa"].get<double>();
        brdf_ = meta["quantity"] == "brdf";
        const bool five = axes_.size() == 4;
        const std::size_t nl = axes_[0].count(), ne = axes_[1].count(), nh = five ? axes_[2].count() : 1;
        planes_ = 1 + axes_.back().count();
        values_.resize(nl * ne * nh * planes_);
        for (std::size_t ih = 0; ih < nh; ++ih)  // canonical (phi_l, phi_e[, H], plane), the last fastest
            for (std::size_t il = 0; il < nl; ++il)
                for (std::size_t p = 0; p < planes_; ++p)
                    for (std::size_t ie = 0; ie < ne; ++ie)
                        values_[((il * ne + ie) * nh + ih) * planes_ + p] =
                            image[(ih * nl + il) * (planes_ * ne) + p * ne + ie];
        dims_ = {nl, ne};
        if (five) dims_.push_back(nh);
        strides_.assign(dims_.size(), planes_);
        for (std::size_t a = dims_.size() - 1; a-- > 0;) strides_[a] = strides_[a + 1] * dims_[a + 1];
        for (const Axis& a : axes_) {
            const double w0 = detail::warp(a.sampling, a.samples.front()), w1 = detail::warp(a.sampling, a.samples.back());
            w0_.push_back(w0);
            scale_.push_back(double(a.count() - 1) / (w1 - w0));
        }
    }

    // The axes (phi_l, phi_e[, H], r).
    const std::vector<Axis>& axes() const { return axes_; }
    bool has_height() const { return axes_.size() == 4; }
    // The values, (n_phi_l, n_phi_e[, n_H], planes) with the last fastest: plane 0 = D, 1 + j = Ĝ(r_j).
    const std::vector<float>& values() const { return values_; }
    std::size_t planes() const { return planes_; }

    // The continuous sample index of x on axis a, from its sampling's warp (§13.3), clamped.
    double index(std::size_t a, double x) const {
        const double n1 = double(axes_[a].count() - 1);
        const double u = (detail::warp(axes_[a].sampling, x) - w0_[a]) * scale_[a];
        return std::min(std::max(u, 0.0), n1);
    }

    // (diffuse, specular) at fibre-frame angles (H ignored without an H axis), §13.4.
    std::array<double, 2> evaluate(double tl, double pl, double tv, double pe, double H) const {
        const double nan = std::numeric_limits<double>::quiet_NaN();
        if (std::isnan(tl) || std::isnan(pl) || std::isnan(tv) || std::isnan(pe) || (has_height() && std::isnan(H)))
            return {nan, nan};
        const double xs[3] = {pl, pe, H};
        const std::size_t k = dims_.size();
        std::size_t i[3];
        double t[3];
        for (std::size_t a = 0; a < k; ++a) {
            const double u = index(a, xs[a]);
            i[a] = std::min(std::size_t(std::floor(u)), dims_[a] - 2);
            t[a] = u - double(i[a]);
        }
        const double rho_l = std::max(std::cos(tl), 0.0), rho_v = std::max(std::cos(tv), 0.0), c = std::cos(tl + tv);
        const bool lit = c > 0.0;
        double r = lit ? 2.0 * rho_l * rho_v / c : 0.0;
        if (!std::isfinite(r)) r = axes_.back().samples.back();
        const double ur = index(axes_.size() - 1, r);
        const std::size_t n_r = planes_ - 1;
        const std::size_t j = n_r > 1 ? std::min(std::size_t(std::floor(ur)), n_r - 2) : 0;
        const double tr = ur - double(j);
        double d = 0.0, g = 0.0;
        for (std::size_t corner = 0; corner < (std::size_t(1) << k); ++corner) {
            double w = 1.0;
            std::size_t o = 0;
            for (std::size_t a = 0; a < k; ++a) {
                const bool up = (corner >> a) & 1;
                w *= up ? t[a] : 1.0 - t[a];
                o += (i[a] + up) * strides_[a];
            }
            d += w * double(values_[o]);
            g += n_r > 1 ? w * ((1.0 - tr) * double(values_[o + 1 + j]) + tr * double(values_[o + 2 + j]))
                         : w * double(values_[o + 1]);
        }
        const double i_d = power_d_ != 1.0 ? std::pow(rho_l, power_d_) * d : rho_l * d;
        const double cn = lit ? std::exp(exponent_ * std::log(c)) : 0.0;
        const double i_s = cn * (power_s_ != 0.0 ? std::pow(rho_l, power_s_) : 1.0) * g / std::sqrt(1.0 + kappa_ * r);
        if (!brdf_) return {i_d, i_s};
        const std::vector<double>& pa = axes_[0].samples;
        const double n_dot_l = std::cos(std::min(std::max(tl, -detail::BRDF_THETA_EDGE), detail::BRDF_THETA_EDGE)) *
                               std::cos(std::min(std::max(pl, pa.front()), pa.back()));
        return {i_d / n_dot_l, i_s / n_dot_l};
    }

private:
    std::vector<Axis> axes_;
    std::vector<float> values_;
    std::vector<std::size_t> dims_, strides_;
    std::vector<double> w0_, scale_;
    std::size_t planes_ = 0;
    double power_d_ = 1.0, power_s_ = 0.0, exponent_ = 0.0, kappa_ = 0.0;
    bool brdf_ = false;
};

class Table {
public:
    // Read and check a table file (FORMAT.md §10), then unfold it. ``max_cells`` bounds the
    // unfolded cells (R47); the header is checked before any pixel is read.
    static Table load(const std::string& path, std::uint64_t max_cells = MAX_LOAD_CELLS) {
        using namespace detail;
        const std::string q = quoted(path);
        sniff(path);
        std::unique_ptr<Imf::MultiPartInputFile> file;
        int parts = 0;
        try {
            file = std::make_unique<Imf::MultiPartInputFile>(path.c_str());
            parts = file->parts();
            file->header(0);
        } catch (const std::exception& e) {
            throw Error("CorruptFileError", q + " is a damaged OpenEXR file: " + e.what());
        }
        const Imf::Header& header = file->header(0);
        check_text(header, q);
        if (parts != 1)
            throw Error("CorruptFileError", q + " has " + std::to_string(parts) + " parts; a table is a single-part file");
        std::string storage = header.hasType() ? header.type()
                              : header.hasTileDescription() ? Imf::TILEDIMAGE : Imf::SCANLINEIMAGE;
        if (storage != Imf::SCANLINEIMAGE) {
            const char* kind = storage == Imf::TILEDIMAGE ? "tiled"
                               : storage == Imf::DEEPSCANLINE ? "deep scanline"
                               : storage == Imf::DEEPTILE ? "deep tiled" : storage.c_str();
            throw Error("CorruptFileError", q + " is a " + kind + " image; a table is a scanline image");
        }
        const auto found = header.find("fibertab");
        if (found == header.end())
            throw Error("ForeignFileError",
                        q + " is an OpenEXR image but not a fibertab table (it has no 'fibertab' attribute)");
        const auto* text_attr = dynamic_cast<const Imf::StringAttribute*>(&found.attribute());
        need(text_attr != nullptr, q, "the 'fibertab' header attribute is not a string");
        const std::string& text = text_attr->value();
        need(text.size() <= MAX_JSON_BYTES, q,
             "the 'fibertab' document is larger than " + std::to_string(MAX_JSON_BYTES) + " bytes");
        need(depth(text) <= MAX_JSON_DEPTH, q,
             "the 'fibertab' document nests deeper than " + std::to_string(MAX_JSON_DEPTH) + " levels");
        json doc;
        try {
            doc = json::parse(text);
        } catch (const json::exception& e) {
            corrupt(q, std::string("the 'fibertab' document is not valid JSON (") + e.what() + ")");
        }
        std::vector<Axis> axes = check(doc, q);

        const Imath::Box2i dw = header.dataWindow();
        const std::int64_t width = std::int64_t(dw.max.x) - dw.min.x + 1, height = std::int64_t(dw.max.y) - dw.min.y + 1;
        const json& lay = doc["layout"];
        if (lay["width"] != json(width) || lay["height"] != json(height))
            corrupt(q, "the image is " + std::to_string(width) + " x " + std::to_string(height) +
                           " pixels but its axes describe " + lay["width"].dump() + " x " + lay["height"].dump());
        std::vector<std::string> names;
        for (auto it = header.channels().begin(); it != header.channels().end(); ++it) names.push_back(it.name());
        std::sort(names.begin(), names.end());
        const bool factored = is_factored(doc);
        if (factored && names != std::vector<std::string>{"factors"})
            corrupt(q, "the channels are " + (names.empty() ? std::string("none") : joined(names)) + ", not factors");
        if (!factored && names != std::vector<std::string>{"diffuse", "specular"})
            corrupt(q, "the channels are " + (names.empty() ? std::string("none") : joined(names)) +
                           ", not diffuse and specular");
        for (auto it = header.channels().begin(); it != header.channels().end(); ++it)
            if (it.channel().xSampling != 1 || it.channel().ySampling != 1)
                corrupt(q, std::string("channel ") + it.name() + " is subsampled (" +
                               std::to_string(it.channel().xSampling) + " x " + std::to_string(it.channel().ySampling) +
                               "); a table stores every pixel");
        if (factored) return load_factored(*file, header, std::move(doc), std::move(axes), path, max_cells);

        // the loader's limits (R47, R48), before any pixel is read
        std::uint64_t cells = 1;
        std::vector<std::string> counts;
        for (const Axis& a : axes) {
            cells *= a.count() * (a.folded ? 2 : 1);
            counts.push_back(std::to_string(a.count()));
        }
        const std::string shape = joined(counts, "x");
        if (cells > max_cells)
            throw Error("TableFileError", q + ": its axes (" + shape + ") describe " + std::to_string(cells) +
                                              " cells, more than the " + std::to_string(max_cells) +
                                              " this loader accepts; pass max_cells=... to load larger tables");
        const double need_bytes = double(cells) * 2.0 * 4.0;
        if (auto mem = memory_bytes(); mem && need_bytes > double(*mem / 2))
            throw Error("TableFileError", q + ": the table (" + shape + ", " + gib(need_bytes) +
                                              " GiB) needs more than half of this machine's " + gib(double(*mem)) +
                                              " GiB of memory");

        // the pixels (R49–R52), read as float (half converts exactly)
        const std::size_t pixels = std::size_t(width) * std::size_t(height);
        std::vector<float> diffuse(pixels), specular(pixels);
        try {
            Imf::InputPart part(*file, 0);
            Imf::FrameBuffer fb;
            fb.insert("diffuse", Imf::Slice::Make(Imf::FLOAT, diffuse.data(), dw));
            fb.insert("specular", Imf::Slice::Make(Imf::FLOAT, specular.data(), dw));
            part.setFrameBuffer(fb);
            part.readPixels(dw.min.y, dw.max.y);
        } catch (const std::exception& e) {
            corrupt(q, std::string("its pixels cannot be read (truncated or damaged): ") + e.what());
        }
        const std::string pixel_type = doc["pixel_type"].get<std::string>();
        for (const auto& [name, data] : {std::pair<const char*, const std::vector<float>*>{"diffuse", &diffuse},
                                          {"specular", &specular}}) {
            Imf::PixelType t = header.channels().findChannel(name)->type;
            if (t != Imf::HALF && t != Imf::FLOAT)
                corrupt(q, std::string("channel ") + name + " holds " + type_name(t) +
                               " pixels; tables hold float32 or float16");
            if (type_name(t) != pixel_type)
                corrupt(q, std::string("channel ") + name + " holds " + type_name(t) +
                               " pixels, but the header says " + pixel_type);
            std::size_t bad = 0;
            for (float v : *data) bad += !std::isfinite(v);
            if (bad)
                corrupt(q, std::string("channel ") + name + " holds " + std::to_string(bad) +
                               " non-finite values (NaN or infinity)");
        }
        return Table(std::move(doc), std::move(axes), diffuse, specular, path);
    }

    const json& meta() const { return meta_; }
    const std::string& path() const { return path_; }
    // "dense" or "factored" (FORMAT.md §13); a factored table's factors are in factored().
    std::string kind() const { return factored_ ? "factored" : "dense"; }
    const FactoredTable* factored() const { return factored_.get(); }
    std::string model() const { return meta_["model"]["name"].get<std::string>(); }
    std::string quantity() const { return meta_["quantity"].get<std::string>(); }
    // The axes, unfolded, in canonical order (theta_l, phi_l, theta_v, phi_e[, H]); a factored
    // table's are (phi_l, phi_e[, H], r).
    const std::vector<Axis>& axes() const { return factored_ ? factored_->axes() : axes_; }
    bool has_height() const { return factored_ ? factored_->has_height() : axes_.size() == 5; }
    std::optional<double> fixed_height() const {
        if (meta_.contains("fixed") && meta_["fixed"].contains("H")) return meta_["fixed"]["H"].get<double>();
        return std::nullopt;
    }
    // The cells, unfolded, canonical order with the last axis fastest: (diffuse, specular) pairs
    // (empty for a factored table).
    const std::vector<float>& data() const { return data_; }

    // (diffuse, specular) of a 4-D table (FORMAT.md §9).
    std::array<double, 2> lookup(double theta_l, double phi_l, double theta_v, double phi_e) const {
        if (has_height()) throw Error("ParameterError", "this table has an H axis: pass H (a height in [0, √3])");
        return interpolate({theta_l, phi_l, theta_v, phi_e, 0.0});
    }

    // (diffuse, specular) at height H: a 5-D table, or a 4-D one at its own fixed height.
    std::array<double, 2> lookup(double theta_l, double phi_l, double theta_v, double phi_e, double H) const {
        if (!has_height()) {
            std::optional<double> fixed = fixed_height();
            if (!fixed) throw Error("ParameterError", "this 4-D table (" + model() + ") has no height H; pass no H");
            if (!(std::fabs(H - *fixed) <= FIXED_HEIGHT_ATOL))
                throw Error("ParameterError", "this 4-D table holds H = " + number(*fixed) + " only; got H = " + number(H));
        }
        return interpolate({theta_l, phi_l, theta_v, phi_e, H});
    }

    // (diffuse, specular) with a topology-map texel b ∈ [0, 1] on the mathematical height H_math:
    // H_eff = clamp(H_math + (0.5 b − 0.25), 0, √3) (FORMAT.md §9, MODEL.md §6.1).
    std::array<double, 2> lookup_topology(double theta_l, double phi_l, double theta_v, double phi_e,
                                          double H_math, double b) const {
        if (!has_height()) throw Error("ParameterError", "a topology map perturbs H, but this 4-D table has no H axis");
        if (!(b >= 0.0 && b <= 1.0))
            throw Error("ParameterError", "topology-map texels b must lie in [0, 1] (MODEL.md §6.1); got " + number(b) +
                                              " (1 of 1 outside)");
        double H = std::min(std::max(H_math + (0.5 * b - 0.25), 0.0), SQRT3);
        return interpolate({theta_l, phi_l, theta_v, phi_e, H});
    }

    // (diffuse, specular) for unit vectors L, V in the fibre frame (T, B, N); 0 below the surface.
    // H as in lookup(); pass std::nullopt for a 4-D table.
    std::array<double, 2> eval(const std::array<double, 3>& L, const std::array<double, 3>& V,
                               std::optional<double> H = std::nullopt) const {
        if (!(L[2] > 0.0) || !(V[2] > 0.0)) return {0.0, 0.0};
        double tl = std::asin(std::clamp(L[0], -1.0, 1.0)), pl = std::atan2(L[1], L[2]);
        double tv = std::asin(std::clamp(V[0], -1.0, 1.0)), pe = std::atan2(V[1], V[2]);
        return H ? lookup(tl, pl, tv, pe, *H) : lookup(tl, pl, tv, pe);
    }

    // Largest i ≤ n − 2 with s[i] ≤ x, x clamped to [s[0], s[n−1]]; t the weight of s[i + 1].
    static std::size_t locate(const std::vector<double>& s, double x, double& t) {
        x = std::min(std::max(x, s.front()), s.back());
        std::size_t i = std::size_t(std::upper_bound(s.begin(), s.end(), x) - s.begin());
        i = i == 0 ? 0 : std::min(i - 1, s.size() - 2);
        t = (x - s[i]) / (s[i + 1] - s[i]);
        return i;
    }

private:
    Table(json meta, std::vector<Axis> stored, const std::vector<float>& diffuse, const std::vector<float>& specular,
          std::string path)
        : meta_(std::move(meta)), path_(std::move(path)) {
        unfold(stored, diffuse, specular);
    }

    static std::string number(double v) {  // the shortest form that reads back as v
        char buf[40];
        for (int digits = 1; digits <= 17; ++digits) {
            std::snprintf(buf, sizeof buf, "%.*g", digits, v);
            if (std::strtod(buf, nullptr) == v) break;
        }
        return buf;
    }

    // The stored image (rows × columns, FORMAT.md §7) as unfolded canonical cells (§8).
    void unfold(const std::vector<Axis>& stored, const std::vector<float>& diffuse, const std::vector<float>& specular) {
        const std::size_t k = stored.size();
        std::vector<std::size_t> n(k), full(k);
        for (std::size_t a = 0; a < k; ++a) {
            n[a] = stored[a].count();
            Axis u = stored[a];
            if (u.folded) {
                u.samples.clear();
                for (std::size_t i = n[a]; i-- > 0;) u.samples.push_back(-stored[a].samples[i]);
                u.samples.insert(u.samples.end(), stored[a].samples.begin(), stored[a].samples.end());
                u.folded = false;
            }
            full[a] = u.count();
            axes_.push_back(std::move(u));
        }
        // canonical positions: 0 theta_l, 1 phi_l, 2 theta_v, 3 phi_e, 4 H
        std::size_t cells = 1;
        for (std::size_t a = 0; a < k; ++a) cells *= full[a];
        data_.assign(2 * cells, 0.0f);
        std::vector<std::size_t> u(k, 0);
        for (std::size_t c = 0; c < cells; ++c) {
            std::size_t i[5] = {0, 0, 0, 0, 0};
            for (std::size_t a = 0; a < k; ++a) i[a] = u[a];
            // a folded axis: the mirrored half (unfolded index < n) is the stored value at the
            // mirrored index, with its partner (phi_l: phi_e, theta_l: theta_v) mirrored too
            for (std::size_t a : {1, 0}) {  // phi_l with phi_e, theta_l with theta_v
                if (!stored[a].folded) continue;
                if (u[a] < n[a]) {
                    i[a] = n[a] - 1 - u[a];
                    i[a + 2] = n[a + 2] - 1 - i[a + 2];
                } else {
                    i[a] = u[a] - n[a];
                }
            }
            const std::size_t iH = k == 5 ? i[4] : 0;
            const std::size_t y = (iH * n[0] + i[0]) * n[2] + i[2];
            const std::size_t x = i[1] * n[3] + i[3];
            const std::size_t pixel = y * (n[1] * n[3]) + x;
            data_[2 * c] = diffuse[pixel];
            data_[2 * c + 1] = specular[pixel];
            for (std::size_t a = k; a-- > 0;) {  // next multi-index, last axis fastest
                if (++u[a] < full[a]) break;
                u[a] = 0;
            }
        }
        strides_.assign(k, 1);
        for (std::size_t a = k - 1; a-- > 0;) strides_[a] = strides_[a + 1] * full[a + 1];
    }

    // Multilinear interpolation over the 2^k corners, in the order of the Python loader (corner
    // bit a for axis a, weights multiplied axis by axis, sums in corner order).
    std::array<double, 2> interpolate(const std::array<double, 5>& x) const {
        if (factored_) return factored_->evaluate(x[0], x[1], x[2], x[3], x[4]);
        const std::size_t k = axes_.size();
        std::size_t i[5];
        double t[5];
        for (std::size_t a = 0; a < k; ++a) i[a] = locate(axes_[a].samples, x[a], t[a]);
        double d = 0.0, s = 0.0;
        for (std::size_t c = 0; c < (std::size_t(1) << k); ++c) {
            double w = 1.0;
            std::size_t cell = 0;
            for (std::size_t a = 0; a < k; ++a) {
                const bool up = (c >> a) & 1;
                w *= up ? t[a] : 1.0 - t[a];
                cell += (i[a] + up) * strides_[a];
            }
            d += w * double(data_[2 * cell]);
            s += w * double(data_[2 * cell + 1]);
        }
        return {d, s};
    }

    static void sniff(const std::string& path) {
        const std::string q = detail::quoted(path);
        struct stat st {};
        if (::stat(path.c_str(), &st) != 0) {
            if (errno == ENOENT) throw Error("TableFileError", q + " does not exist");
            throw Error("TableFileError", "cannot read " + q + ": " + std::strerror(errno));
        }
        if (S_ISDIR(st.st_mode)) throw Error("TableFileError", q + " is a folder, not a table file");
        std::FILE* fh = std::fopen(path.c_str(), "rb");
        if (!fh) throw Error("TableFileError", "cannot read " + q + ": " + std::strerror(errno));
        unsigned char magic[4] = {0, 0, 0, 0};
        std::size_t got = std::fread(magic, 1, 4, fh);
        std::fclose(fh);
        if (got != 4 || magic[0] != 0x76 || magic[1] != 0x2f || magic[2] != 0x31 || magic[3] != 0x01)
            throw Error("ForeignFileError", q + " is not an OpenEXR file");
    }

    // Every string of the header is UTF-8 (R6): attribute names, string attributes, channel names.
    static void check_text(const Imf::Header& header, const std::string& q) {
        bool ok = true;
        for (auto it = header.begin(); ok && it != header.end(); ++it) {
            ok = detail::valid_utf8(it.name());
            if (const auto* s = dynamic_cast<const Imf::StringAttribute*>(&it.attribute())) ok = ok && detail::valid_utf8(s->value());
            if (const auto* v = dynamic_cast<const Imf::StringVectorAttribute*>(&it.attribute()))
                for (const std::string& s : v->value()) ok = ok && detail::valid_utf8(s);
        }
        for (auto it = header.channels().begin(); ok && it != header.channels().end(); ++it)
            ok = detail::valid_utf8(it.name());
        if (!ok) detail::corrupt(q, "its header holds text that is not UTF-8");
    }

    Table(json meta, std::shared_ptr<const FactoredTable> factored, std::string path)
        : meta_(std::move(meta)), path_(std::move(path)), factored_(std::move(factored)) {}

    // The rest of load() for a factored file (§13.6): R47 and R48 on its values, the one channel.
    static Table load_factored(Imf::MultiPartInputFile& file, const Imf::Header& header, json doc,
                               std::vector<Axis> axes, const std::string& path, std::uint64_t max_cells) {
        using namespace detail;
        const std::string q = quoted(path);
        std::uint64_t cells = 1;
        std::vector<std::string> counts;
        for (const Axis& a : axes) counts.push_back(std::to_string(a.count()));
        for (std::size_t a = 0; a + 1 < axes.size(); ++a) cells *= axes[a].count();
        cells *= 1 + axes.back().count();  // every plane of every (phi_l, phi_e[, H])
        const std::string shape = joined(counts, "x");
        if (cells > max_cells)
            throw Error("TableFileError", q + ": its axes (" + shape + ") describe " + std::to_string(cells) +
                                              " cells, more than the " + std::to_string(max_cells) +
                                              " this loader accepts; pass max_cells=... to load larger tables");
        const double need_bytes = double(cells) * 4.0;
        if (auto mem = memory_bytes(); mem && need_bytes > double(*mem / 2))
            throw Error("TableFileError", q + ": the table (" + shape + ", " + gib(need_bytes) +
                                              " GiB) needs more than half of this machine's " + gib(double(*mem)) +
                                              " GiB of memory");
        const Imath::Box2i dw = header.dataWindow();
        const std::size_t pixels = std::size_t(dw.max.x - dw.min.x + 1) * std::size_t(dw.max.y - dw.min.y + 1);
        std::vector<float> image(pixels);
        try {
            Imf::InputPart part(file, 0);
            Imf::FrameBuffer fb;
            fb.insert("factors", Imf::Slice::Make(Imf::FLOAT, image.data(), dw));
            part.setFrameBuffer(fb);
            part.readPixels(dw.min.y, dw.max.y);
        } catch (const std::exception& e) {
            corrupt(q, std::string("its pixels cannot be read (truncated or damaged): ") + e.what());
        }
        const std::string pixel_type = doc["pixel_type"].get<std::string>();
        const Imf::PixelType t = header.channels().findChannel("factors")->type;
        if (t != Imf::HALF && t != Imf::FLOAT)
            corrupt(q, std::string("channel factors holds ") + type_name(t) + " pixels; tables hold float32 or float16");
        if (type_name(t) != pixel_type)
            corrupt(q, std::string("channel factors holds ") + type_name(t) + " pixels, but the header says " + pixel_type);
        std::size_t bad = 0;
        for (float v : image) bad += !std::isfinite(v);
        if (bad) corrupt(q, "channel factors holds " + std::to_string(bad) + " non-finite values (NaN or infinity)");
        auto factored = std::make_shared<const FactoredTable>(doc, std::move(axes), image);
        return Table(std::move(doc), std::move(factored), path);
    }

    json meta_;
    std::vector<Axis> axes_;
    std::vector<std::size_t> strides_;
    std::vector<float> data_;
    std::string path_;
    std::shared_ptr<const FactoredTable> factored_;
};

}  // namespace fibertab
