"""The driver: jitted rollouts, their static capacities, the host loop that grows them and
writes results, the HDF5/XDMF files and the compilation cache."""
