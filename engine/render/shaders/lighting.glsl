// The one lighting model of every draw (city, polygons, impostors) and of the accuracy renders:
// colour = albedo * (ambient + sun * max(N.L, 0)). Python reference: engine.render.lighting.Sunlight.shade.
uniform vec3 sun_direction;   // towards the sun, unit
uniform vec3 sun_colour;
uniform vec3 ambient_colour;
vec3 shade(vec3 albedo, vec3 normal) {
    float diffuse = max(dot(normalize(normal), sun_direction), 0.0);
    return albedo * (ambient_colour + sun_colour * diffuse);
}
