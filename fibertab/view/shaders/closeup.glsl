// closeup.glsl: the close-up level of detail, explicit fibres by a 2-D ray cast in the cross-section
// of the local tile (MODEL.md 1.3). The GLSL twin of fibertab/view/closeup.py, line by line: a
// sample at position x across the tile (fibre radii) starts a viewing ray at (x, y0) down along
// -u_V (y0 just above the profile's top); the first unit circle (or floor) it meets is the visible point; a shadow ray from there
// along u_L decides whether it is lit; (i_d, i_s) = (max(0, n.L), S) there when lit, else 0.
// The footprint average of (i_d, i_s) is the table's (I_d, I_s) (MODEL.md §14).

const int CU_MAX_TILES = 32;   // a ray is followed across at most this many tiles
const float CU_EPS = 1e-5;
const float CU_LIFT = 1e-3;    // the rays start this far above the profile's top

struct CuProfile {
    vec2 c0;        // the circles of one tile (fibre radii; x across, y along N)
    vec2 c1;
    int count;      // 1 or 2 circles
    float period;   // P
    bool has_floor; // Poulin-Fournier: a floor y = 0 under the cylinders
    float y0;       // the rays' start: just above the top
    float bottom;
};

// Hast's tile at height H (MODEL.md 5.2): the low fibre at (0, 0), the high one at (a, H), P = 2a.
CuProfile cu_hast(float H)
{
    H = clamp(H, 0.0, 1.7320508075688772);
    float a = sqrt(4.0 - H * H);    // 2 cos(beta) with H = 2 sin(beta), without trigonometry
    return CuProfile(vec2(0.0), vec2(a, H), 2, 2.0 * a, false, H + 1.0 + CU_LIFT, -1.0);
}

// Poulin-Fournier (MODEL.md 4.1): cylinders every d with their axes at height h over the floor.
CuProfile cu_poulin(float d, float h)
{
    return CuProfile(vec2(0.0, h), vec2(0.0, h), 1, d, true, h + 1.0 + CU_LIFT, 0.0);
}

// The nearest t > eps of the ray o + t dir with the periodic circles within `span` of o.x along x.
// Tiles are visited in the ray's direction of travel, and the walk stops at the first tile that
// begins beyond the nearest hit so far (its circles can only be met later along the ray).
float cu_hit(vec2 o, vec2 dir, CuProfile p, float span, out vec2 centre)
{
    float best = 1e30;
    centre = vec2(0.0);
    float reach = o.x + span * sign(dir.x);
    float right = max(p.c0.x, p.c1.x);   // tile k's circles lie in x in [kP - 1, kP + right + 1]
    int lo = int(floor((min(o.x, reach) - right - 1.0) / p.period));
    int hi = int(floor((max(o.x, reach) + 1.0) / p.period));
    int n = min(hi - lo, 2 * CU_MAX_TILES);
    bool forward = dir.x >= 0.0;
    for (int i = 0; i <= n; ++i) {
        int k = forward ? lo + i : hi - i;
        float x0 = float(k) * p.period;
        if (best < 1e29) {
            float xb = o.x + best * dir.x;
            if (forward ? xb < x0 - 1.0 : xb > x0 + right + 1.0)
                break;
        }
        for (int j = 0; j < p.count; ++j) {
            vec2 c = (j == 0 ? p.c0 : p.c1) + vec2(x0, 0.0);
            vec2 q = o - c;
            float b = dot(q, dir);
            float disc = b * b - (dot(q, q) - 1.0);
            float t = -b - sqrt(max(disc, 0.0));
            if (disc > 0.0 && t > CU_EPS && t < best) {
                best = t;
                centre = c;
            }
        }
    }
    return best;
}

// Whether the ray o + t dir (t > eps) meets any of the periodic circles within `span` of o.x.
bool cu_blocked(vec2 o, vec2 dir, CuProfile p, float span)
{
    float reach = o.x + span * sign(dir.x);
    float right = max(p.c0.x, p.c1.x);
    int lo = int(floor((min(o.x, reach) - right - 1.0) / p.period));
    int hi = int(floor((max(o.x, reach) + 1.0) / p.period));
    int n = min(hi - lo, 2 * CU_MAX_TILES);
    for (int i = 0; i <= n; ++i) {
        float x0 = float(lo + i) * p.period;
        for (int j = 0; j < p.count; ++j) {
            vec2 q = o - ((j == 0 ? p.c0 : p.c1) + vec2(x0, 0.0));
            float b = dot(q, dir);
            float disc = b * b - (dot(q, q) - 1.0);
            if (disc > 0.0 && -b - sqrt(disc) > CU_EPS)
                return true;
        }
    }
    return false;
}

// S at the fibre-frame normal n = (0, sin phi, cos phi): Phong (R.V)^n, Blinn (n.h)^n, times n.L with spec_cos.
float cu_lobe(vec3 n, vec3 L, vec3 V, float exponent, int blinn, int spec_cos)
{
    float nl = dot(n, L);
    float base = blinn == 1 ? dot(n, normalize(L + V)) : 2.0 * nl * dot(n, V) - dot(L, V);
    float S = base > 0.0 ? pow(base, exponent) : 0.0;
    return spec_cos == 1 ? S * max(nl, 0.0) : S;
}

// The visible point of the sample at tile position x seen along V (fibre frame): false if the viewing
// ray passes through a contact point (measure zero); else its position and normal n (fibre frame).
bool cu_visible(float x, vec3 V, CuProfile p, out vec2 hit, out vec3 n)
{
    // the 2-D direction u_V = (sin phi_E, cos phi_E), without trigonometry (exact in float32)
    vec2 uv = normalize(V.yz);
    vec2 o = vec2(x, p.y0);
    vec2 dv = -uv;                      // down the viewing ray from (x, y0)
    float span = min((p.y0 - p.bottom) * abs(uv.x / uv.y), float(CU_MAX_TILES) * p.period);
    vec2 centre;
    float t = cu_hit(o, dv, p, span, centre);
    float t_floor = p.y0 / max(-dv.y, 1e-12);
    if (p.has_floor && !(t < t_floor)) {
        hit = vec2(o.x + t_floor * dv.x, 0.0);
        n = vec3(0.0, 0.0, 1.0);
        return true;
    }
    if (!(t < 1e29))
        return false;
    hit = o + t * dv;
    vec2 r = hit - centre;
    n = vec3(0.0, r.x, r.y) / length(r);
    return true;
}

// (i_d, i_s) at a visible point (hit, n) for the light L: 0 unless it faces u_L and its shadow ray is clear.
vec2 cu_lit(vec2 hit, vec3 n, vec3 L, vec3 V, CuProfile p, float exponent, int blinn, int spec_cos)
{
    if (!(L.z > 0.0))
        return vec2(0.0);
    vec2 ul = normalize(L.yz);
    if (dot(n.yz, ul) <= 0.0)
        return vec2(0.0);
    float span_l = min(max(p.y0 - hit.y, 0.0) * abs(ul.x / ul.y), float(CU_MAX_TILES) * p.period);
    if (cu_blocked(hit, ul, p, span_l))
        return vec2(0.0);
    return vec2(max(dot(n, L), 0.0), cu_lobe(n, L, V, exponent, blinn, spec_cos));
}

// (i_d, i_s) of one sample at tile position x, for fibre-frame unit vectors L, V (x: T, y: B, z: N).
vec2 cu_sample(float x, vec3 L, vec3 V, CuProfile p, float exponent, int blinn, int spec_cos)
{
    vec2 hit;
    vec3 n;
    if (!(V.z > 0.0) || !cu_visible(x, V, p, hit, n))
        return vec2(0.0);
    return cu_lit(hit, n, L, V, p, exponent, blinn, spec_cos);
}

// The average over `count` samples spread evenly over the footprint [xi - w/2, xi + w/2] (in tiles)
// of (i_d, i_s) for each of two lights: (i_d, i_s) of light 0 in .xy, of light 1 in .zw. The
// viewing ray is cast once per sample, the shadow rays once per sample and light.
vec4 cu_footprint2(float xi, float w, int count, vec3 L0, vec3 L1, vec2 on, vec3 V, CuProfile p,
                   float exponent, int blinn, int spec_cos)
{
    vec4 acc = vec4(0.0);
    if (!(V.z > 0.0))
        return acc;
    for (int j = 0; j < count; ++j) {
        float s = xi + w * ((float(j) + 0.5) / float(count) - 0.5);
        vec2 hit;
        vec3 n;
        if (!cu_visible(fract(s) * p.period, V, p, hit, n))
            continue;
        if (on.x > 0.0)
            acc.xy += cu_lit(hit, n, L0, V, p, exponent, blinn, spec_cos);
        if (on.y > 0.0)
            acc.zw += cu_lit(hit, n, L1, V, p, exponent, blinn, spec_cos);
    }
    return acc / float(count);
}
