float unused_function() { return 1.0; }
