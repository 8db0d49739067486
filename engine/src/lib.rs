//! Graph model, typed ports, validation, scheduler, content-addressed cache and plugin host.
