// The depth pre-pass: no colour, so the shading pass runs each pixel's effect once
// (llvmpipe shades every fragment that passes the depth test, so overdraw is paid in full).
void main() {}
