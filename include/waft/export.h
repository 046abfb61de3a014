/* Symbol visibility of the public API: the shared library exports only what carries WAFT_API
   (everything else is built with -fvisibility=hidden). */
#ifndef WAFT_EXPORT_H
#define WAFT_EXPORT_H

#if defined(_WIN32)
#define WAFT_API
#else
#define WAFT_API __attribute__((visibility("default")))
#endif

#endif
