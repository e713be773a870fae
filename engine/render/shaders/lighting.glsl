// The one lighting model of every draw (city, polygons, impostors) and of the accuracy renders:
//   colour = albedo * (sky_ambient * sky + sun * sun_visible * max(N.L_sun, 0) + lamps) + specular
// sky: the ambient map's sky-view factor (1 without it); sun_visible: 1, or 0 in a shadow (the sun's direct
// term stays apart from ambient and lamps for that); lamps: the point lights, flat (the thesis' per-impostor
// approximation, sum att (ambient + diffuse) colour, N.L taken as 1) or, with per_pixel_lamps, the key light's
// diffuse part times max(N.L_key, 0) from the surface normal, plus the specular Ks (N.H)^n of the key light.
// Python reference of the sun and sky part: engine.render.lighting.Sunlight.shade.
uniform vec3 sun_direction;   // towards the sun, unit
uniform vec3 sun_colour;      // direct light, already faded out below the horizon (Sunlight.direct)
uniform vec3 ambient_colour;  // sky ambient at a sky-view factor of 1
uniform bool per_pixel_lamps;
uniform bool lamp_specular;
uniform float lamp_shininess;          // n of the thesis (3)
uniform float lamp_specular_strength;  // Ks
uniform bool sky_on;    // the ambient map's sky-view factor (else 1)
uniform bool lamps_on;  // the point lights
struct Light {
    float sky;           // sky-view factor 0..1
    float sun_visible;   // 0..1
    vec3 lamps;          // flat sum of the point lights (per-fragment surfaces: already with N.L)
    vec3 key_direction;  // unit, towards the key light
    vec3 key_colour;     // its diffuse part inside lamps (0: nothing per pixel)
};
Light open_sky() { return Light(1.0, 1.0, vec3(0.0), vec3(0.0, 1.0, 0.0), vec3(0.0)); }
vec3 lamps_at(vec3 n, vec3 to_eye, Light l, out vec3 specular) {
    // the point lights on a unit normal n: the flat sum, with the key light's share times max(N.L, 0) instead of
    // times 1 when per_pixel_lamps, and its specular (added after the albedo)
    specular = vec3(0.0);
    if (!per_pixel_lamps) return l.lamps;
    if (lamp_specular) {
        vec3 h = normalize(l.key_direction + to_eye);
        specular = l.key_colour * (lamp_specular_strength * pow(max(dot(n, h), 0.0), lamp_shininess));
    }
    return l.lamps + l.key_colour * (max(dot(n, l.key_direction), 0.0) - 1.0);
}
vec3 shade_with(vec3 albedo, vec3 normal, vec3 to_eye, Light l) {
    vec3 n = normalize(normal);
    vec3 specular;
    vec3 lamps = lamps_at(n, to_eye, l, specular);
    return albedo * (ambient_colour * l.sky + sun_colour * (l.sun_visible * max(dot(n, sun_direction), 0.0)) + lamps)
         + specular;
}
vec3 shade(vec3 albedo, vec3 normal) { return shade_with(albedo, normal, vec3(0.0, 1.0, 0.0), open_sky()); }
