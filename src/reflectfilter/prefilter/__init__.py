"""The 3D-Reflection-Pre-Filter: Algorithm 1 of the paper and its stages, one module each."""
