# ports/host: see the owning module's README; targets defined here are named in orvs_fw/CMakeLists.txt
