// An agent's light from its instance attributes, where the lighting plugin declared them
// (systems/lighting.py: ambient -> sky, lamp_code -> lamps, key colour and direction); open sky otherwise.
#include "light_code.glsl"
#include "shadows.glsl"
Light agent_light() {
    Light l = open_sky();
#ifdef INSTANCE_ambient
    if (sky_on) l.sky = i_ambient;
#endif
#ifdef INSTANCE_lamp_code
    if (lamps_on) {
        l.lamps = rgb9e5(i_lamp_code.x);
        if (per_pixel_lamps) {  // the flat mode needs only the sum
            l.key_colour = rgb9e5(i_lamp_code.y);
            l.key_direction = octahedral(i_lamp_code.z);
        }
    }
#endif
    return l;
}
float agent_sun_visible(vec3 p, vec3 n) {
    // the sun at a camera-relative point p of the agent: under its shadow line (ShadowCoverage's ``shadow``
    // column, a plane over the feet) it is gone, softened over 4 cm; times the shadow maps
    float visible = 1.0;
#ifdef INSTANCE_shadow
    if (shadow_heights_on) {
        vec3 local = p - i_position;
        float line = i_shadow.y + i_shadow.z * local.x + i_shadow.w * local.z;
        visible = smoothstep(line - 0.02, line + 0.02, local.y);
    }
#endif
    return visible * shadow_map_visibility(p, n);
}
