# The default profile changes nothing: the sizes of conf/domain and conf/train hold.
