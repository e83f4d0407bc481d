// closeup.glsl: the close-up level of detail, explicit fibres by a 2-D ray cast in the cross-section
// of the local tile (MODEL.md 1.3). The GLSL twin of fibertab/view/closeup.py, line by line: a
// sample at position x across the tile (fibre radii) starts a viewing ray at (x, y0) down along
// -u_V; the first unit circle (or floor) it meets is the visible point; a shadow ray from there
// along u_L decides whether it is lit; (i_d, i_s) = (max(0, n.L), S) there when lit, else 0.
// The footprint average of (i_d, i_s) is the table's (I_d, I_s) (MODEL.md §14).

const int CU_MAX_TILES = 32;   // a ray is followed across at most this many tiles
const float CU_EPS = 1e-5;

struct CuProfile {
    vec2 c0;        // the circles of one tile (fibre radii; x across, y along N)
    vec2 c1;
    int count;      // 1 or 2 circles
    float period;   // P
    bool has_floor; // Poulin-Fournier: a floor y = 0 under the cylinders
    float y0;       // the rays' start: one radius above the top
    float bottom;
};

// Hast's tile at height H (MODEL.md 5.2): the low fibre at (0, 0), the high one at (a, H), P = 2a.
CuProfile cu_hast(float H)
{
    H = clamp(H, 0.0, 1.7320508075688772);
    float a = sqrt(4.0 - H * H);    // 2 cos(beta) with H = 2 sin(beta), without trigonometry
    return CuProfile(vec2(0.0), vec2(a, H), 2, 2.0 * a, false, H + 2.0, -1.0);
}

// Poulin-Fournier (MODEL.md 4.1): cylinders every d with their axes at height h over the floor.
CuProfile cu_poulin(float d, float h)
{
    return CuProfile(vec2(0.0, h), vec2(0.0, h), 1, d, true, h + 2.0, 0.0);
}

// The nearest t > eps of the ray o + t dir with the periodic circles within `span` of o.x along x.
float cu_hit(vec2 o, vec2 dir, CuProfile p, float span, out vec2 centre)
{
    float best = 1e30;
    centre = vec2(0.0);
    float reach = o.x + span * sign(dir.x);
    int lo = int(floor((min(o.x, reach) - 1.0 - p.period) / p.period));
    int hi = int(ceil((max(o.x, reach) + 1.0) / p.period));
    hi = min(hi, lo + 2 * CU_MAX_TILES);
    for (int k = lo; k <= hi; ++k) {
        for (int j = 0; j < p.count; ++j) {
            vec2 c = (j == 0 ? p.c0 : p.c1) + vec2(float(k) * p.period, 0.0);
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

// S at the fibre-frame normal n = (0, sin phi, cos phi): Phong (R.V)^n, Blinn (n.h)^n, times n.L with spec_cos.
float cu_lobe(vec3 n, vec3 L, vec3 V, float exponent, int blinn, int spec_cos)
{
    float nl = dot(n, L);
    float base = blinn == 1 ? dot(n, normalize(L + V)) : 2.0 * nl * dot(n, V) - dot(L, V);
    float S = base > 0.0 ? pow(base, exponent) : 0.0;
    return spec_cos == 1 ? S * max(nl, 0.0) : S;
}

// (i_d, i_s) of one sample at tile position x, for fibre-frame unit vectors L, V (x: T, y: B, z: N).
vec2 cu_sample(float x, vec3 L, vec3 V, CuProfile p, float exponent, int blinn, int spec_cos)
{
    if (!(L.z > 0.0) || !(V.z > 0.0))
        return vec2(0.0);
    // the 2-D directions u_V = (sin phi_E, cos phi_E) and u_L, without trigonometry (exact in float32)
    vec2 uv = normalize(V.yz);
    vec2 ul = normalize(L.yz);
    // the visible point: down the viewing ray from (x, y0)
    vec2 o = vec2(x, p.y0);
    vec2 dv = -uv;
    float span = min((p.y0 - p.bottom) * abs(uv.x / uv.y), float(CU_MAX_TILES) * p.period);
    vec2 centre;
    float t = cu_hit(o, dv, p, span, centre);
    vec3 n;
    vec2 hit;
    if (p.has_floor && !(t < p.y0 / max(-dv.y, 1e-12))) {
        hit = o + (p.y0 / max(-dv.y, 1e-12)) * dv;
        hit.y = 0.0;
        n = vec3(0.0, 0.0, 1.0);
    } else if (t < 1e29) {
        hit = o + t * dv;
        vec2 r = hit - centre;
        n = vec3(0.0, r.x, r.y) / length(r);
    } else {
        return vec2(0.0);   // through a contact point: measure zero
    }
    // lit: facing u_L and the shadow ray misses every circle
    if (dot(n.yz, ul) <= 0.0)
        return vec2(0.0);
    float span_l = min(max(p.y0 - hit.y, 0.0) * abs(ul.x / ul.y), float(CU_MAX_TILES) * p.period);
    vec2 unused;
    if (cu_hit(hit, ul, p, span_l, unused) < 1e29)
        return vec2(0.0);
    return vec2(max(dot(n, L), 0.0), cu_lobe(n, L, V, exponent, blinn, spec_cos));
}

// The average of `count` samples spread evenly over the footprint [xi - w/2, xi + w/2] (in tiles).
vec2 cu_footprint(float xi, float w, int count, vec3 L, vec3 V, CuProfile p, float exponent, int blinn, int spec_cos)
{
    vec2 acc = vec2(0.0);
    for (int j = 0; j < count; ++j) {
        float s = xi + w * ((float(j) + 0.5) / float(count) - 0.5);
        acc += cu_sample(fract(s) * p.period, L, V, p, exponent, blinn, spec_cos);
    }
    return acc / float(count);
}
