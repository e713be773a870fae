// An agent's light from its instance attributes, where the lighting plugin declared them
// (systems/lighting.py: ambient -> sky, lamp_light / key_direction / key_colour -> lamps); open sky otherwise.
Light agent_light() {
    Light l = open_sky();
#ifdef INSTANCE_ambient
    if (sky_on) l.sky = i_ambient;
#endif
#ifdef INSTANCE_lamp_light
    if (lamps_on) {
        l.lamps = i_lamp_light;
        l.key_direction = i_key_direction;
        l.key_colour = i_key_colour;
    }
#endif
    return l;
}
