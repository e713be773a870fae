// An agent's light from its instance attributes, where the lighting plugin declared them
// (systems/lighting.py: ambient -> sky, lamp_code -> lamps, key colour and direction); open sky otherwise.
#include "light_code.glsl"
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
