/* What anisph-hypre binds: MPI start-up, hypre's IJ interface, BoomerAMG and its Krylov. */
#include <mpi.h>
#include <HYPRE.h>
#include <HYPRE_utilities.h>
#include <HYPRE_IJ_mv.h>
#include <HYPRE_parcsr_ls.h>
