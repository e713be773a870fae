#version 330
// Depth only (shadow casters): the depth test and write need no colour.
void main() {}
