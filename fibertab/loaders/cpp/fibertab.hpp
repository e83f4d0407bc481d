// fibertab.hpp: load fibertab tables in C++ and look values up in them (header only, C++17).
//
// The C++ twin of the Python loader (fibertab.load, Table.eval_angles) and of docs/FORMAT.md,
// which it follows to the letter: it opens a single-part scanline OpenEXR file, checks every
// rule of FORMAT.md §10 with the same messages (its JSON rule of §5 byte for byte, the offset
// table before any allocation), reads the pixels a block of rows at a time straight into the
// unfolded table (§8; peak memory: the table plus one block, R48), and looks values up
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
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

namespace fibertab {

using json = nlohmann::ordered_json;  // objects keep the document's key order, as Python's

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

// Python's json.dumps(v, ensure_ascii=False, separators=(", ", ": ")) of a double: repr's
// shortest digits, fixed notation for decimal exponents -4 ≤ e < 16, else d.ddde±XX.
inline std::string python_float(double v) {
    std::string s = json(v).dump();  // nlohmann: the shortest digits that read back as v
    std::string sign;
    if (!s.empty() && s[0] == '-') { sign = "-"; s.erase(0, 1); }
    std::string mant = s, digits;
    int exp10 = 0;
    if (std::size_t e = s.find_first_of("eE"); e != std::string::npos) {
        mant = s.substr(0, e);
        exp10 = std::atoi(s.c_str() + e + 1);
    }
    std::size_t dot = mant.find('.');
    std::string ip = dot == std::string::npos ? mant : mant.substr(0, dot);
    std::string fp = dot == std::string::npos ? "" : mant.substr(dot + 1);
    digits = ip + fp;
    int point = int(ip.size()) + exp10;  // value = 0.digits × 10^point
    std::size_t lead = digits.find_first_not_of('0');
    if (lead == std::string::npos) return sign + "0.0";
    digits.erase(0, lead);
    point -= int(lead);
    while (digits.size() > 1 && digits.back() == '0') digits.pop_back();
    const int e = point - 1;  // the decimal exponent of the first digit
    if (e >= -4 && e < 16) {
        if (point <= 0) return sign + "0." + std::string(std::size_t(-point), '0') + digits;
        if (std::size_t(point) >= digits.size()) return sign + digits + std::string(point - digits.size(), '0') + ".0";
        return sign + digits.substr(0, point) + "." + digits.substr(point);
    }
    char ebuf[16];
    std::snprintf(ebuf, sizeof ebuf, "e%c%02d", e < 0 ? '-' : '+', e < 0 ? -e : e);
    return sign + digits.substr(0, 1) + (digits.size() > 1 ? "." + digits.substr(1) : "") + ebuf;
}

inline void python_dump(const json& v, std::string& out) {
    if (v.is_object()) {
        out += '{';
        bool first = true;
        for (auto it = v.begin(); it != v.end(); ++it) {
            out += first ? "" : ", ";
            first = false;
            out += json(it.key()).dump(-1, ' ', false, json::error_handler_t::replace) + ": ";
            python_dump(it.value(), out);
        }
        out += '}';
    } else if (v.is_array()) {
        out += '[';
        for (std::size_t i = 0; i < v.size(); ++i) {
            out += i ? ", " : "";
            python_dump(v[i], out);
        }
        out += ']';
    } else if (v.is_number_float()) {
        out += python_float(v.get<double>());
    } else {
        out += v.dump(-1, ' ', false, json::error_handler_t::replace);
    }
}

// A JSON value in a message, as the Python loader shows it: json.dumps with ", " and ": ",
// non-ASCII as is, keys in document order, cut to its first 80 characters (code points).
inline std::string shown(const json& v) {
    std::string s;
    python_dump(v, s);
    std::size_t chars = 0, i = 0;
    for (; i < s.size(); ++i)
        if ((static_cast<unsigned char>(s[i]) & 0xC0) != 0x80 && chars++ == 80) break;
    return s.substr(0, i);
}

// --- the JSON acceptance rule of FORMAT.md §5 (R13), byte for byte as the Python loader --------

inline constexpr const char* MAX_JSON_INTEGER = "9007199254740991";  // 2^53 − 1

inline std::string at_byte(std::size_t at, const std::string& what) { return "byte " + std::to_string(at) + ": " + what; }

inline std::string unexpected(const std::string& raw, std::size_t at) {
    if (at >= raw.size()) return at_byte(at, "the document ends early");
    const unsigned char c = static_cast<unsigned char>(raw[at]);
    if (c == 0) return at_byte(at, "a NUL byte");
    if (at == 0 && raw.compare(0, 3, "\xEF\xBB\xBF") == 0) return at_byte(0, "a byte-order mark (U+FEFF)");
    char buf[40];
    if (c >= 0x21 && c <= 0x7E) std::snprintf(buf, sizeof buf, "unexpected character '%c'", c);
    else std::snprintf(buf, sizeof buf, "unexpected byte 0x%02x", c);
    return at_byte(at, buf);
}

inline std::size_t skip_ws(const std::string& raw, std::size_t pos) {
    while (pos < raw.size() && (raw[pos] == ' ' || raw[pos] == '\t' || raw[pos] == '\n' || raw[pos] == '\r')) ++pos;
    return pos;
}

inline int hex4(const std::string& raw, std::size_t at) {  // the value of 4 hex digits, or -1
    if (at + 4 > raw.size()) return -1;
    int v = 0;
    for (std::size_t k = at; k < at + 4; ++k) {
        const char c = raw[k];
        const int d = c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 : c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1;
        if (d < 0) return -1;
        v = v * 16 + d;
    }
    return v;
}

inline void append_utf8(std::string& out, unsigned cp) {
    if (cp < 0x80) out += char(cp);
    else if (cp < 0x800) { out += char(0xC0 | (cp >> 6)); out += char(0x80 | (cp & 0x3F)); }
    else if (cp < 0x10000) { out += char(0xE0 | (cp >> 12)); out += char(0x80 | ((cp >> 6) & 0x3F)); out += char(0x80 | (cp & 0x3F)); }
    else { out += char(0xF0 | (cp >> 18)); out += char(0x80 | ((cp >> 12) & 0x3F)); out += char(0x80 | ((cp >> 6) & 0x3F)); out += char(0x80 | (cp & 0x3F)); }
}

// The string at raw[pos] == '"': its end (past the closing quote) and decoded value, or a fault.
inline std::optional<std::string> scan_string(const std::string& raw, std::size_t& pos, std::string& value) {
    const std::size_t n = raw.size();
    std::size_t i = pos + 1;
    constexpr std::size_t none = std::string::npos;
    std::size_t high = none;  // a high surrogate escape waiting for its low half
    unsigned high_cp = 0;
    value.clear();
    // pass 1, as Python's regex: the string's syntax up to its closing quote
    while (true) {
        if (i >= n) return at_byte(n, "the document ends early");
        const unsigned char c = static_cast<unsigned char>(raw[i]);
        if (c == '"') break;
        if (c == 0) return at_byte(i, "a NUL byte");
        if (c < 0x20) {
            char buf[40];
            std::snprintf(buf, sizeof buf, "control character 0x%02x in a string", c);
            return at_byte(i, buf);
        }
        if (c == '\\') {
            const char e = i + 1 < n ? raw[i + 1] : '\0';
            if (e == 'u') {
                if (hex4(raw, i + 2) < 0) return at_byte(i, "invalid escape in a string");
                i += 6;
            } else if (i + 1 < n && std::strchr("\"\\/bfnrt", e) && e != '\0') {
                i += 2;
            } else {
                return at_byte(i, "invalid escape in a string");
            }
            continue;
        }
        ++i;
    }
    const std::size_t end = i + 1;
    // pass 2: surrogate pairs, and the decoded value (keys are compared decoded)
    for (i = pos + 1; i < end - 1;) {
        if (raw[i] != '\\') {
            if (high != none) return at_byte(high, "a lone surrogate escape");
            value += raw[i++];
            continue;
        }
        const char e = raw[i + 1];
        if (e != 'u') {
            if (high != none) return at_byte(high, "a lone surrogate escape");
            const char* from = "\"\\/bfnrt";
            const char* to = "\"\\/\b\f\n\r\t";
            value += to[std::strchr(from, e) - from];
            i += 2;
            continue;
        }
        const unsigned cp = unsigned(hex4(raw, i + 2));
        if (high != none) {
            if (cp < 0xDC00 || cp > 0xDFFF || i != high + 6) return at_byte(high, "a lone surrogate escape");
            append_utf8(value, 0x10000 + ((high_cp - 0xD800) << 10) + (cp - 0xDC00));
            high = none;
        } else if (cp >= 0xD800 && cp <= 0xDBFF) {
            high = i;
            high_cp = cp;
        } else if (cp >= 0xDC00 && cp <= 0xDFFF) {
            return at_byte(i, "a lone surrogate escape");
        } else {
            append_utf8(value, cp);
        }
        i += 6;
    }
    if (high != none) return at_byte(high, "a lone surrogate escape");
    pos = end;
    return std::nullopt;
}

// Whether a number out of float64's range is too large (true) or only too small (false: read as 0).
inline bool overflows(const std::string& text) {
    const std::size_t npos = std::string::npos, e = text.find_first_of("eE"), i = text[0] == '-' ? 1 : 0;
    const std::string mant = text.substr(i, e == npos ? npos : e - i);
    long long exp = 0;
    if (e != npos) {
        std::size_t k = e + 1;
        const bool neg = text[k] == '-';
        if (text[k] == '+' || text[k] == '-') ++k;
        for (; k < text.size(); ++k) exp = std::min<long long>(exp * 10 + (text[k] - '0'), 1LL << 40);
        if (neg) exp = -exp;
    }
    const std::size_t dot = mant.find('.');
    const std::string ip = mant.substr(0, dot), fp = dot == npos ? "" : mant.substr(dot + 1);
    const std::size_t nz = ip.find_first_not_of('0');
    if (nz != npos) return (long long)(ip.size() - nz) - 1 + exp > 0;
    const std::size_t fz = fp.find_first_not_of('0');
    return fz != npos && -(long long)fz - 1 + exp > 0;
}

// The number at raw[pos] ('-' or a digit): its end, or a fault.
inline std::optional<std::string> scan_number(const std::string& raw, std::size_t& pos) {
    const std::size_t n = raw.size(), start = pos;
    std::size_t i = pos;
    auto digit = [&](std::size_t k) { return k < n && raw[k] >= '0' && raw[k] <= '9'; };
    if (raw[i] == '-') ++i;
    if (!digit(i)) return at_byte(start, "invalid number");
    if (raw[i] == '0') ++i;
    else while (digit(i)) ++i;
    bool integer = true;
    if (i < n && raw[i] == '.' && digit(i + 1)) {
        integer = false;
        i += 1;
        while (digit(i)) ++i;
    }
    if (i < n && (raw[i] == 'e' || raw[i] == 'E')) {
        std::size_t k = i + 1;
        if (k < n && (raw[k] == '+' || raw[k] == '-')) ++k;
        if (digit(k)) {
            integer = false;
            while (digit(k)) ++k;
            i = k;
        }
    }
    const std::string text = raw.substr(start, i - start);
    if (integer) {
        const std::string mag = text[0] == '-' ? text.substr(1) : text;
        const std::string top = MAX_JSON_INTEGER;
        if (mag.size() > top.size() || (mag.size() == top.size() && mag > top))
            return at_byte(start, "integer " + text.substr(0, 40) + " beyond ±" + top);
    } else {
        double v = 0.0;
        const auto res = std::from_chars(text.data(), text.data() + text.size(), v);
        if (res.ec == std::errc::result_out_of_range) {  // overflow, or an underflow that Python reads as 0
            if (overflows(text)) return at_byte(start, "number " + text.substr(0, 40) + " beyond float64");
        } else if (!std::isfinite(v)) {
            return at_byte(start, "number " + text.substr(0, 40) + " beyond float64");
        }
    }
    pos = i;
    return std::nullopt;
}

// The first way the bytes break FORMAT.md §5's JSON rule, or nothing (then nlohmann reads them
// exactly as Python's json module does).
inline std::optional<std::string> json_fault(const std::string& raw) {
    const std::size_t n = raw.size();
    std::vector<std::optional<std::vector<std::string>>> stack;  // per open container: its keys, or none (array)
    std::size_t pos = skip_ws(raw, 0);
    bool want_key = false;
    std::string value;
    while (true) {
        if (want_key) {
            if (pos >= n || raw[pos] != '"') return unexpected(raw, pos);
            const std::size_t key_at = pos;
            if (auto fault = scan_string(raw, pos, value)) return fault;
            auto& keys = *stack.back();
            if (std::find(keys.begin(), keys.end(), value) != keys.end())
                return at_byte(key_at, "duplicate key " + shown(json(value)));
            keys.push_back(value);
            pos = skip_ws(raw, pos);
            if (pos >= n || raw[pos] != ':') return unexpected(raw, pos);
            pos = skip_ws(raw, pos + 1);
            want_key = false;
        }
        const int c = pos < n ? static_cast<unsigned char>(raw[pos]) : -1;
        if (c == '{' || c == '[') {
            if (c == '{') stack.emplace_back(std::vector<std::string>{});
            else stack.emplace_back(std::nullopt);
            pos = skip_ws(raw, pos + 1);
            const char close = c == '{' ? '}' : ']';
            if (pos < n && raw[pos] == close) {
                stack.pop_back();
                ++pos;
            } else {
                want_key = c == '{';
                continue;
            }
        } else if (c == '"') {
            if (auto fault = scan_string(raw, pos, value)) return fault;
        } else if (c == '-' || (c >= '0' && c <= '9')) {
            if (auto fault = scan_number(raw, pos)) return fault;
        } else if (raw.compare(pos, 4, "true") == 0 || raw.compare(pos, 4, "null") == 0) {
            pos += 4;
        } else if (raw.compare(pos, 5, "false") == 0) {
            pos += 5;
        } else {
            return unexpected(raw, pos);
        }
        // after a value: a separator, the end of containers, or the end of the document
        while (true) {
            pos = skip_ws(raw, pos);
            if (stack.empty()) {
                if (pos == n) return std::nullopt;
                return at_byte(pos, raw[pos] == '\0' ? "a NUL byte" : "data after the document");
            }
            const int d = pos < n ? static_cast<unsigned char>(raw[pos]) : -1;
            if (d == ',') {
                pos = skip_ws(raw, pos + 1);
                want_key = stack.back().has_value();
                break;
            }
            if (d == (stack.back().has_value() ? '}' : ']')) {
                stack.pop_back();
                ++pos;
                continue;
            }
            return unexpected(raw, pos);
        }
    }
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
    const bool height = a.name == "H";  // R54: angles in [−π/2, π/2], H in [0, √3], bounds included
    const double lo = height ? 0.0 : -0.5 * M_PI, hi = height ? SQRT3 : 0.5 * M_PI;
    need(a.samples.front() >= lo && a.samples.back() <= hi, where,
         "axis " + a.name + ": samples must lie in " + (height ? "[0, √3]" : "[-π/2, π/2]"));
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

// --- where the pixels lie, from the file's own bytes (FORMAT.md §3; R49, R53) -------------------

inline constexpr int LOSSLESS_LINES[5] = {1, 1, 1, 16, 32};  // none, rle, zips, zip, piz: scanlines per chunk
inline const char* const COMPRESSION_NAMES[14] = {"none", "rle", "zips", "zip", "piz", "pxr24", "b44", "b44a",
                                                   "dwaa", "dwab", "htj2k256", "htj2k32", "lj2k", "zstd"};

struct RawLayout {
    int compression = 0;
    std::int64_t y_min = 0, y_max = 0;
    std::uint64_t header_end = 0;  // the offset table starts here
    std::uint64_t size = 0;        // of the file
    std::uint64_t chunks() const {
        const std::int64_t lines = LOSSLESS_LINES[compression];
        return std::uint64_t((y_max - y_min + lines) / lines);
    }
};

inline std::int64_t le(const unsigned char* p, int bytes) {
    std::uint64_t v = 0;
    for (int k = bytes; k-- > 0;) v = (v << 8) | p[k];
    return bytes == 4 ? std::int64_t(std::int32_t(std::uint32_t(v))) : std::int64_t(v);
}

// A chlist attribute's structure: name NUL, int32 type, 4 bytes, int32 x and y sampling; NUL ends it.
inline bool chlist_ok(const std::string& raw) {
    std::size_t pos = 0;
    while (pos < raw.size() && raw[pos] != '\0') {
        const std::size_t end = raw.find('\0', pos);
        if (end == std::string::npos || end + 17 > raw.size()) return false;
        pos = end + 17;
    }
    return true;
}

// The compression, data window rows and end of the header of a single-part scanline EXR, from
// its bytes; nothing for any other file, or one too damaged to say (OpenEXR then names the fault).
inline std::optional<RawLayout> raw_layout(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    unsigned char head[8];
    if (!in.read(reinterpret_cast<char*>(head), 8)) return std::nullopt;
    if (std::uint64_t(le(head + 4, 4)) & (0x200 | 0x800 | 0x1000)) return std::nullopt;
    auto cstring = [&](std::string& out) {
        out.clear();
        for (int k = 0; k <= 256; ++k) {
            const int c = in.get();
            if (c == EOF) return false;
            if (c == 0) return true;
            out += char(c);
        }
        return false;
    };
    std::optional<int> compression;
    std::optional<std::array<std::int64_t, 4>> window;
    bool channels = false;
    std::string name, kind;
    while (true) {
        if (!cstring(name)) return std::nullopt;
        if (name.empty()) break;
        unsigned char sz[4];
        if (!cstring(kind) || !in.read(reinterpret_cast<char*>(sz), 4)) return std::nullopt;
        const std::int64_t size = le(sz, 4);
        if (size < 0) return std::nullopt;
        if (name == "compression" && kind == "compression" && size == 1) {
            const int c = in.get();
            if (c == EOF) return std::nullopt;
            compression = c;
        } else if (name == "dataWindow" && kind == "box2i" && size == 16) {
            unsigned char b[16];
            if (!in.read(reinterpret_cast<char*>(b), 16)) return std::nullopt;
            window = std::array<std::int64_t, 4>{le(b, 4), le(b + 4, 4), le(b + 8, 4), le(b + 12, 4)};
        } else if (name == "channels" && kind == "chlist") {
            std::string raw(std::size_t(size), '\0');
            if (!in.read(raw.data(), size) || !chlist_ok(raw)) return std::nullopt;
            channels = true;
        } else {
            in.seekg(size, std::ios::cur);
        }
        if (!in) return std::nullopt;
    }
    const std::streamoff end = in.tellg();
    struct stat st {};
    if (end < 0 || ::stat(path.c_str(), &st) != 0) return std::nullopt;
    if (!compression || !window || !channels || std::uint64_t(end) > std::uint64_t(st.st_size) ||
        (*window)[3] < (*window)[1])
        return std::nullopt;
    RawLayout lay;
    lay.compression = *compression;
    lay.y_min = (*window)[1];
    lay.y_max = (*window)[3];
    lay.header_end = std::uint64_t(end);
    lay.size = std::uint64_t(st.st_size);
    return lay;
}

// Why the file cannot hold the pixels its header declares, from its offset table: a chunk
// missing (offset 0, as an interrupted write leaves it) or beyond the end of the file.
inline std::optional<std::string> chunk_fault(const std::string& path, const RawLayout& lay) {
    const std::uint64_t n = lay.chunks(), start = lay.header_end, size = lay.size;
    const std::string sz = std::to_string(size);
    auto lost = [&](std::uint64_t k) {
        return "chunk " + std::to_string(k) + " of " + std::to_string(n) +
               " is missing or lies beyond the end of the file (" + sz + " bytes)";
    };
    if (start + 8 * n > size)
        return "the file ends at byte " + sz + ", inside its offset table of " + std::to_string(n) + " chunks";
    std::ifstream in(path, std::ios::binary);
    in.seekg(std::streamoff(start));
    std::vector<unsigned char> block;
    std::uint64_t last = 0, last_k = 0;
    bool any = false;
    for (std::uint64_t done = 0; done < n;) {
        const std::uint64_t k = std::min<std::uint64_t>(n - done, 1 << 17);
        block.resize(8 * k);
        if (!in.read(reinterpret_cast<char*>(block.data()), std::streamsize(8 * k))) return lost(done);
        for (std::uint64_t i = 0; i < k; ++i) {
            const std::uint64_t o = std::uint64_t(le(block.data() + 8 * i, 8));
            if (o < start + 8 * n || o > size - 8) return lost(done + i);
            if (!any || o > last) { last = o; last_k = done + i; any = true; }
        }
        done += k;
    }
    unsigned char leader[8];
    in.seekg(std::streamoff(last));
    if (!in.read(reinterpret_cast<char*>(leader), 8)) return lost(last_k);
    const std::int64_t packed = le(leader + 4, 4);
    if (packed < 0 || last + 8 + std::uint64_t(packed) > size) return lost(last_k);
    return std::nullopt;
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
        const std::optional<RawLayout> raw = raw_layout(path);
        if (raw && raw->compression > 4)
            throw Error("CorruptFileError",
                        q + ": its pixels are " +
                            (raw->compression < 14 ? std::string(COMPRESSION_NAMES[raw->compression])
                                                   : "code " + std::to_string(raw->compression)) +
                            "-compressed; a table uses a lossless compression (none, rle, zips, zip or piz)");
        std::unique_ptr<Imf::MultiPartInputFile> file;
        int parts = 0;
        try {
            file = std::make_unique<Imf::MultiPartInputFile>(path.c_str());
            parts = file->parts();
            file->header(0);
        } catch (const std::exception& e) {
            // OpenEXR 3.1 reads the offset table when it opens a file: a file cut inside it is
            // refused there, for what it is (R49, as the Python loader says), not as a bad header
            if (raw)
                if (const auto fault = chunk_fault(path, *raw))
                    corrupt(q, "its pixels cannot be read (truncated or damaged): " + *fault);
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
        if (const auto fault = json_fault(text)) corrupt(q, "the 'fibertab' document is not valid JSON (" + *fault + ")");
        json doc;
        try {
            doc = json::parse(text);  // cannot fail: json_fault accepts only what both loaders read alike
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
        if (!raw) throw Error("CorruptFileError", q + " is a damaged OpenEXR file: its header cannot be parsed");
        if (factored) return load_factored(*file, header, *raw, std::move(doc), std::move(axes), path, max_cells);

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

        // every chunk of pixels in the file (R49), from the offset table, before any allocation
        if (const auto fault = chunk_fault(path, *raw))
            corrupt(q, "its pixels cannot be read (truncated or damaged): " + *fault);
        // the pixels' types (R50, R51), then the pixels (R49, R52), read as float (half converts
        // exactly) a block of rows at a time, each cell put straight where it belongs unfolded (§8)
        const std::string pixel_type = doc["pixel_type"].get<std::string>();
        for (const char* name : {"diffuse", "specular"}) {
            Imf::PixelType t = header.channels().findChannel(name)->type;
            if (t != Imf::HALF && t != Imf::FLOAT)
                corrupt(q, std::string("channel ") + name + " holds " + type_name(t) +
                               " pixels; tables hold float32 or float16");
            if (type_name(t) != pixel_type)
                corrupt(q, std::string("channel ") + name + " holds " + type_name(t) +
                               " pixels, but the header says " + pixel_type);
        }
        Table table(std::move(doc), axes, path);
        table.read_cells(*file, dw, axes, q);
        return table;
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
    Table(json meta, const std::vector<Axis>& stored, std::string path) : meta_(std::move(meta)), path_(std::move(path)) {
        for (const Axis& a : stored) {  // the unfolded axes (§8): [−s_{k−1}, …, −s_0, s_0, …, s_{k−1}]
            Axis u = a;
            if (u.folded) {
                u.samples.clear();
                for (std::size_t i = a.count(); i-- > 0;) u.samples.push_back(-a.samples[i]);
                u.samples.insert(u.samples.end(), a.samples.begin(), a.samples.end());
                u.folded = false;
            }
            axes_.push_back(std::move(u));
        }
        const std::size_t k = axes_.size();
        strides_.assign(k, 1);
        for (std::size_t a = k - 1; a-- > 0;) strides_[a] = strides_[a + 1] * axes_[a + 1].count();
    }

    static std::string number(double v) {  // the shortest form that reads back as v
        char buf[40];
        for (int digits = 1; digits <= 17; ++digits) {
            std::snprintf(buf, sizeof buf, "%.*g", digits, v);
            if (std::strtod(buf, nullptr) == v) break;
        }
        return buf;
    }

    // Read the stored image (rows × columns, FORMAT.md §7) into the unfolded canonical cells (§8):
    // at most BLOCK_BYTES of rows per channel at a time, so the peak memory is the table's cells
    // plus one block (R48), never a second copy of the table.
    static constexpr std::size_t BLOCK_BYTES = std::size_t(32) << 20;

    void read_cells(Imf::MultiPartInputFile& file, const Imath::Box2i& dw, const std::vector<Axis>& stored,
                    const std::string& q) {
        const std::size_t k = stored.size();
        std::size_t n[5] = {1, 1, 1, 1, 1}, full[5] = {1, 1, 1, 1, 1}, off[5] = {0, 0, 0, 0, 0};
        std::size_t cells = 1;
        for (std::size_t a = 0; a < k; ++a) {
            n[a] = stored[a].count();
            full[a] = axes_[a].count();
            off[a] = stored[a].folded ? n[a] : 0;  // the stored (positive) half of a folded axis
            cells *= full[a];
        }
        data_.assign(2 * cells, 0.0f);
        const std::size_t width = std::size_t(dw.max.x - dw.min.x + 1), height = std::size_t(dw.max.y - dw.min.y + 1);
        const std::size_t step = std::max<std::size_t>(1, BLOCK_BYTES / (4 * width));
        std::vector<float> diffuse, specular;
        std::size_t bad[2] = {0, 0};
        for (std::size_t y0 = 0; y0 < height; y0 += step) {
            const std::size_t rows = std::min(step, height - y0);
            diffuse.resize(rows * width);
            specular.resize(rows * width);
            const Imath::Box2i box(Imath::V2i(dw.min.x, dw.min.y + int(y0)), Imath::V2i(dw.max.x, dw.min.y + int(y0 + rows) - 1));
            try {
                Imf::InputPart part(file, 0);
                Imf::FrameBuffer fb;
                fb.insert("diffuse", Imf::Slice::Make(Imf::FLOAT, diffuse.data(), box));
                fb.insert("specular", Imf::Slice::Make(Imf::FLOAT, specular.data(), box));
                part.setFrameBuffer(fb);
                part.readPixels(box.min.y, box.max.y);
            } catch (const std::exception& e) {
                detail::corrupt(q, std::string("its pixels cannot be read (truncated or damaged): ") + e.what());
            }
            for (std::size_t r = 0; r < rows; ++r) {
                const std::size_t y = y0 + r;  // y = (i_H n_theta_l + i_theta_l) n_theta_v + i_theta_v
                const std::size_t iv = y % n[2], g = y / n[2], it = g % n[0], iH = g / n[0];
                for (std::size_t x = 0; x < width; ++x) {
                    const std::size_t ip = x / n[3], ie = x % n[3];
                    std::size_t cell = (off[0] + it) * strides_[0] + (off[1] + ip) * strides_[1] + iv * strides_[2] +
                                       ie * strides_[3];
                    if (k == 5) cell += iH * strides_[4];
                    const float d = diffuse[r * width + x], s = specular[r * width + x];
                    bad[0] += !std::isfinite(d);
                    bad[1] += !std::isfinite(s);
                    data_[2 * cell] = d;
                    data_[2 * cell + 1] = s;
                }
            }
        }
        const char* names[2] = {"diffuse", "specular"};
        for (int c = 0; c < 2; ++c)
            if (bad[c])
                detail::corrupt(q, std::string("channel ") + names[c] + " holds " + std::to_string(bad[c]) +
                                       " non-finite values (NaN or infinity)");
        if (!stored[0].folded && !stored[1].folded) return;
        // the mirrored halves: the value at (−a, −b) of a folded axis and its partner (phi_l with
        // phi_e, theta_l with theta_v) is the stored value at (a, b)
        std::size_t u[5] = {0, 0, 0, 0, 0};
        for (std::size_t c = 0; c < cells; ++c) {
            std::size_t rest = c;
            for (std::size_t a = k; a-- > 0;) {
                u[a] = rest % full[a];
                rest /= full[a];
            }
            std::size_t src[5] = {u[0], u[1], u[2], u[3], u[4]};
            bool mirrored = false;
            for (std::size_t a : {1, 0}) {
                if (!stored[a].folded || u[a] >= n[a]) continue;
                src[a] = 2 * n[a] - 1 - u[a];
                src[a + 2] = full[a + 2] - 1 - src[a + 2];
                mirrored = true;
            }
            if (!mirrored) continue;
            std::size_t from = 0;
            for (std::size_t a = 0; a < k; ++a) from += src[a] * strides_[a];
            data_[2 * c] = data_[2 * from];
            data_[2 * c + 1] = data_[2 * from + 1];
        }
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
    // In the order of the dense path and of the Python loader: R47, R48, R49 (the offset table),
    // R50, R51, the pixels (R49), R52.
    static Table load_factored(Imf::MultiPartInputFile& file, const Imf::Header& header, const detail::RawLayout& raw,
                               json doc, std::vector<Axis> axes, const std::string& path, std::uint64_t max_cells) {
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
        if (const auto fault = chunk_fault(path, raw))
            corrupt(q, "its pixels cannot be read (truncated or damaged): " + *fault);
        const std::string pixel_type = doc["pixel_type"].get<std::string>();
        const Imf::PixelType t = header.channels().findChannel("factors")->type;
        if (t != Imf::HALF && t != Imf::FLOAT)
            corrupt(q, std::string("channel factors holds ") + type_name(t) + " pixels; tables hold float32 or float16");
        if (type_name(t) != pixel_type)
            corrupt(q, std::string("channel factors holds ") + type_name(t) + " pixels, but the header says " + pixel_type);
        const Imath::Box2i dw = header.dataWindow();
        const std::size_t pixels = std::size_t(dw.max.x - dw.min.x + 1) * std::size_t(dw.max.y - dw.min.y + 1);
        std::vector<float> image(pixels);  // a factored table is small: read whole (§13: 6 MB for the default)
        try {
            Imf::InputPart part(file, 0);
            Imf::FrameBuffer fb;
            fb.insert("factors", Imf::Slice::Make(Imf::FLOAT, image.data(), dw));
            part.setFrameBuffer(fb);
            part.readPixels(dw.min.y, dw.max.y);
        } catch (const std::exception& e) {
            corrupt(q, std::string("its pixels cannot be read (truncated or damaged): ") + e.what());
        }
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
